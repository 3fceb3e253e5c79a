"""Tools on flight logs: replay, plot, log info/export/recover/import."""
