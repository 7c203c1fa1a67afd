# Status of the UR controller as the driver sees it (topic /driver/robot_status): why the arm
# does or does not move. Modes are UR's RTDE values (ur_rtde getRobotMode / getSafetyMode).
std_msgs/Header header
int8 robot_mode             # -1 NO_CONTROLLER, 0 DISCONNECTED, 1 CONFIRM_SAFETY, 2 BOOTING, 3 POWER_OFF,
                            # 4 POWER_ON, 5 IDLE, 6 BACKDRIVE, 7 RUNNING, 8 UPDATING_FIRMWARE
string robot_mode_name
int8 safety_mode            # 1 NORMAL, 2 REDUCED, 3 PROTECTIVE_STOP, 4 RECOVERY, 5 SAFEGUARD_STOP,
                            # 6 SYSTEM_EMERGENCY_STOP, 7 ROBOT_EMERGENCY_STOP, 8 VIOLATION, 9 FAULT, ...
string safety_mode_name
bool program_running        # the control script (ur_rtde's, or the External Control program) runs
float64 speed_scaling       # [-] 0 ... 1: speed slider x the controller's own speed scaling
bool connected              # the driver is connected to the controller
bool ready                  # motion commands are executed now (no fault)
bool twist_enabled          # /cmd_twist is obeyed (teaching enabled through /driver/enable_twist)
string fault                # why the arm cannot move; '' when ready
