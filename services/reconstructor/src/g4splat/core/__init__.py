"""Process-wide service plumbing: settings."""
