"""A trial in 3D for Foxglove: transforms, scene entities, plots and logs (docs/view.md)."""
