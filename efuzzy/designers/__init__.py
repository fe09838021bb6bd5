"""Built-in controller designers (registered through entry points)."""
