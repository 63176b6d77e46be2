# Progress of a trial campaign (published transient-local).
# Trial counts cover every run of the campaign (a resumed run goes on counting); counts of
# attempts cover this run only.
std_msgs/Header header
string campaign_id
# Design name: paper | uniform | file | suggested | adaptive
string design
# Trials the campaign will have: its plan (adaptive design: its budget over all pegs, at least
# the trials proposed so far).
uint32 trials_total
# Trials with a recorded outcome (SUCCESS, PARTIAL, FAILURE or REJECTED).
uint32 trials_done
# Trials recorded SUCCESS, PARTIAL and FAILURE.
uint32 succeeded
uint32 partial
uint32 failed
# Attempts that ended ABORTED in this run (an attempt, not a trial: an aborted trial runs again,
# so one trial can add several).
uint32 aborted_attempts
# Trials recorded REJECTED: their command can never run (invalid set). A busy cell's rejected
# attempts run again and are not counted.
uint32 rejected
# succeeded / trials_done (0 when nothing is done yet).
float64 success_rate
# Seconds since this run of the campaign started.
float64 elapsed_s
# Estimated seconds to completion at this run's pace (-1 when unknown).
float64 eta_s
# True once this run has ended: complete, stopped at its limit, or stopped with trials left
# (trials_not_run > 0).
bool finished
# Trials without an outcome that this run left: while it runs, those set aside because they
# kept aborting; once it has stopped short (e.g. at --max-outage), every trial of the plan
# without an outcome. A resumed run tries them again.
uint32 trials_not_run
# Cells the scheduler is not sending to right now (robot unreachable or aborting), with the
# reason and the seconds until the next try (same order).
string[] waiting_cells
string[] waiting_reasons
float64[] waiting_retry_in_s
