# One step of a skill sequence.
string skill          # name in the skill library
string method         # "dmp" | "gmr"
float64[] start       # [rad] optional start override (empty = as learned)
float64[] goal        # [rad] optional goal override (empty = as learned)
float64 duration      # [s] 0 = as demonstrated
float64 dwell         # [s] hold after the step
string gripper        # "", "open", "close": after the step
