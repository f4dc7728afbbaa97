"""Configuration: the protocol-schema machinery and the study folder's layout."""
