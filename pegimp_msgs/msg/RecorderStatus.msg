# What the recorder has on disk: published (transient-local) after every flush and when a bag
# is opened or closed. The counts are of messages written and flushed to the bag's files.
std_msgs/Header header
# The bag directory this recorder writes.
string output_dir
# Messages on disk in this bag, all topics.
uint64 flushed_messages
# pegimp_msgs/msg/TrialResult messages on disk in this bag, all topics of that type.
uint64 trial_results
# Per recorded topic, its name and the messages of it on disk (same order).
string[] topics
uint64[] topic_counts
# True once the bag is closed (metadata written); no more messages go into it.
bool closed
