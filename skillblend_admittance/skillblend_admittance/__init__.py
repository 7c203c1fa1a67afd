"""skillblend_admittance."""
