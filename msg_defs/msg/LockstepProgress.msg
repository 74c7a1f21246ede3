# Lockstep under a simulated clock: how far one consumer of the clock has got.  Consumers
# publish it on /lockstep; the clock's source (road_profile_publisher with publish_clock,
# ride_bag play --lockstep) keeps simulated time at most its lead ahead of the slowest.
uint8 JOINING=0                  # ready: its inputs and outputs are matched, nothing received yet
uint8 RUNNING=1                  # everything received up to `stamp` is processed
uint8 LEAVING=2                  # shutting down: do not wait for this consumer
uint8 WAITING=3                  # present, but some of its inputs or outputs are not matched yet
string node                      # fully qualified name of the consumer
uint8 state
# JOINING and WAITING: its endpoints (fully qualified topic names) and how many endpoints each is matched to,
# as the consumer sees it.  The source holds the start while one of them has matched fewer than the source's
# own graph knows on that topic: a consumer that has not discovered a publisher yet would otherwise count
# as matched, and miss the first blocks.  Empty in RUNNING and LEAVING.
string[] subscribed              # the topics it takes
uint32[] publishers_matched      # the publishers matched on each
string[] published               # the topics it publishes
uint32[] subscribers_matched     # the subscribers matched on each
builtin_interfaces/Time stamp    # simulated time up to which every input received is processed
