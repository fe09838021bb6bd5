"""Built-in SDP solver backends (registered through entry points)."""
