# Progress of a trial campaign (published transient-local).
std_msgs/Header header
string campaign_id
# Design name: paper | uniform | file | suggested
string design
uint32 trials_total
uint32 trials_done
uint32 succeeded
uint32 partial
uint32 failed
# Attempts that ended ABORTED in this run (an attempt, not a trial: an aborted trial runs again,
# so one trial can add several).
uint32 aborted_attempts
uint32 rejected
# succeeded / trials_done (0 when nothing is done yet).
float64 success_rate
# Seconds since the campaign (this run of it) started.
float64 elapsed_s
# Estimated seconds to completion (-1 when unknown).
float64 eta_s
# True when every trial has a final result.
bool finished
# Planned trials without an outcome that this run has set aside (they kept aborting, or the
# campaign stopped at --max-outage); a resumed run tries them again.
uint32 trials_not_run
# Cells the scheduler is not sending to right now (robot unreachable or aborting), with the
# reason and the seconds until the next try (same order).
string[] waiting_cells
string[] waiting_reasons
float64[] waiting_retry_in_s
