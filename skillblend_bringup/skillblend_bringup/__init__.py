"""skillblend_bringup."""
