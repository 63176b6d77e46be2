# Outcome of one trial, one per TrialCommand.
uint8 SUCCESS=1
uint8 PARTIAL=2
uint8 FAILURE=3
uint8 ABORTED=4
uint8 REJECTED=5

std_msgs/Header header
string campaign_id
uint32 trial_id
# Attempt number echoed from the TrialCommand.
uint32 attempt
string peg
ImpedanceParameters parameters
# One of the constants above. PARTIAL: final depth between the partial and success thresholds.
uint8 outcome
# Human-readable reason (rejection reason, abort cause, break condition).
string detail
# Duration of the trial on the robot, s.
float64 duration_s
# Final insertion depth below the hole entry, m (positive = deeper).
float64 insertion_depth_m
# Peak external wrench during the trial (N, Nm), per axis by magnitude.
geometry_msgs/Wrench peak_wrench
# Registry name of the backend that ran the trial (e.g. sim, sunrise)
string backend
# Final TCP z in the cell's task frame, m (success below -0.200, partial below -0.180).
float64 final_z_m
# Number of wrench samples streamed during the trial.
uint32 wrench_samples
# False when the trial never reached the robot (rejected, unreachable, aborted before start).
bool trial_started
# True when REJECTED because the command itself can never run (invalid parameter set, peg or
# time limit); retrying it is pointless. False for every other outcome.
bool command_invalid
# Wrench samples the robot side reported streaming; differs from wrench_samples when samples
# were lost on the way (the trial's recorded wrench data is then incomplete). Last, so that the
# serialized message ends 4-byte aligned (DDS pads it otherwise and bags would differ by bytes).
uint32 wrench_samples_expected
