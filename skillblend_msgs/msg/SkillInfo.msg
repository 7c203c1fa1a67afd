# Summary of a learned skill.
string name
string[] methods     # learned methods, e.g. ["dmp", "gmr"]
uint32 n_demos
uint32 dof
string space         # "joint" | "cartesian"
float64 duration     # [s] as demonstrated (after idle trimming, if requested)
