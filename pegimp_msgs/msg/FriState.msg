# The FRI session as the fri_monitor node sees it (published on every decimated sample and
# when the link goes silent).
std_msgs/Header header

uint8 IDLE=0
uint8 MONITORING_WAIT=1
uint8 MONITORING_READY=2
uint8 COMMANDING_WAIT=3
uint8 COMMANDING_ACTIVE=4
uint8 POOR=0
uint8 FAIR=1
uint8 GOOD=2
uint8 EXCELLENT=3

bool connected              # a monitoring message arrived within the node's link timeout
string version              # "1.x", "2.5", "2.7", "1.x/2.5" (bare, not yet telling); "" none yet
uint8 session_state
string session_state_name
uint8 quality
string quality_name
uint32 send_period_ms
uint32 receive_multiplier
uint32 sequence_counter
string wrench_source        # "measured" (FRI 2.7 externalForce), "estimated" (from external torques)
uint64 received             # monitoring datagrams received (valid or not)
uint64 replied              # command messages sent
uint64 decode_errors
uint64 refused_commanding   # messages in COMMANDING states left unanswered on purpose
uint64 missed_incoming      # sequence counters skipped on the way in
