"""jamming_sim."""
