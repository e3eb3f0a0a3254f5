"""jamming_control."""
