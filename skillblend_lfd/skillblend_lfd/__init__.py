"""skillblend_lfd."""
