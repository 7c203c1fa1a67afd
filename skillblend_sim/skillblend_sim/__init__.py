"""skillblend_sim."""
