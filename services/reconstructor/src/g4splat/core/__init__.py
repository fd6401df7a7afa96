"""Process-wide plumbing every layer may use: settings, CPU threads, user-facing errors."""
