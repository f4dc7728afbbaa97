"""The shoulder study's exports of calibrated series: C3D and OpenSim files of each task trial."""
