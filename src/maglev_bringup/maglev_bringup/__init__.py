"""Launch, configuration and command-line entry points for the maglev stack."""
