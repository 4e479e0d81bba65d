"""Built-in map-building methods of sonarmap, one module each, registered by entry point."""
