"""skillblend_blend."""
