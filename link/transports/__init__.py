"""The concrete transports, one module each; import them from :mod:`link.transport`."""
