"""Built-in file formats of sonarmap, one module each, registered by entry point."""
