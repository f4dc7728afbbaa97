"""Package data of the report: the Jinja2 template and the stylesheet (a package so they ship)."""
