"""The lockstep's bookkeeping without ROS (nodes/lockstep.py :class:`ConsumerBook`); the clock source and its
consumers in real processes are in test_node_road.py and test_suite.py."""
from ros2_tire_ride.nodes.lockstep import ConsumerBook
from ros2_tire_ride_msgs.msg import LockstepProgress as P

LEAD_S, START = 0.2, 1_000_000_000


def graph(**counts):
    """A source's graph: topic -> endpoints known (0 for any other topic)."""
    return lambda topic: counts.get(topic.strip('/').replace('/', '_'), 0)


def test_the_start_waits_for_a_consumer_short_of_what_the_source_knows():
    """A consumer that has not discovered a node yet counts itself matched (it knows no publisher to match):
    the source, which has discovered every consumer, holds the start until the reported matches reach what its
    own graph counts on each topic, inputs and outputs alike."""
    book = ConsumerBook(LEAD_S, 10.0)
    pubs, subs = graph(ride_state=1, road_profile=1), graph(ride_state=2)
    book.update('/hybrid', P.JOINING, 0, 0.0, [('/road/profile', 1)], [('/ride/state', 2)])
    book.update('/spectral', P.JOINING, 0, 0.0, [('/ride/state', 0), ('/road/profile', 1)], [])
    assert book.short_of(pubs, subs) == \
        '/spectral has matched 0 of the 1 publishers on /ride/state that this source knows'
    book.update('/spectral', P.JOINING, 0, 0.1, [('/ride/state', 1), ('/road/profile', 1)], [])
    assert book.short_of(pubs, subs) is None
    # the writer's side: the hybrid node's ride/state has not matched the second reader yet
    book.update('/hybrid', P.JOINING, 0, 0.2, [('/road/profile', 1)], [('/ride/state', 1)])
    assert book.short_of(pubs, subs) == \
        '/hybrid has matched 1 of the 2 subscribers on /ride/state that this source knows'
    # more matches than the source knows (it has not discovered some node itself yet) are not a shortfall
    book.update('/hybrid', P.JOINING, 0, 0.3, [('/road/profile', 1)], [('/ride/state', 3)])
    assert book.short_of(pubs, subs) is None


def test_waiting_leaving_and_running_consumers_hold_no_start_by_their_matches():
    book = ConsumerBook(LEAD_S, 10.0)
    pubs = graph(ride_state=1)
    none = graph()
    # WAITING holds the start on its own (ConsumerBook.waiting), its matches are not looked at again
    book.update('/a', P.WAITING, 0, 0.0, [('/ride/state', 0)], [])
    assert '/a' in book.waiting and book.short_of(pubs, none) is None
    book.update('/a', P.JOINING, 0, 0.1, [('/ride/state', 0)], [])
    assert '/a' not in book.waiting and book.short_of(pubs, none).startswith('/a has matched 0 of the 1')
    # a RUNNING report carries no endpoints: nothing stale is checked
    book.update('/a', P.RUNNING, START, 0.2)
    assert book.short_of(pubs, none) is None
    # a consumer that leaves is forgotten, matches and all
    book.update('/b', P.JOINING, 0, 0.3, [('/ride/state', 0)], [])
    book.update('/b', P.LEAVING, 0, 0.4)
    assert book.short_of(pubs, none) is None and book.dropped['/b'] == 'left'


def test_horizon_is_the_lead_past_the_slowest_and_a_stalled_consumer_expires():
    book = ConsumerBook(LEAD_S, 1.0)
    assert book.horizon_ns(START) is None                      # no consumer: no limit
    book.update('/a', P.JOINING, 0, 0.0)
    assert book.horizon_ns(START) == START - 1 + 200_000_000   # joined, nothing processed
    book.update('/a', P.RUNNING, START + 50_000_000, 0.0)
    book.update('/b', P.RUNNING, START + 10_000_000, 0.0)
    assert book.horizon_ns(START) == START + 210_000_000 and book.slowest()[0] == '/b'
    book.update('/b', P.RUNNING, START + 5_000_000, 0.5)       # progress never goes back
    assert book.horizon_ns(START) == START + 210_000_000
    # a block ending at 1.24 s waits for /b (1.01 + 0.2), not /a (1.05 + 0.2); /b has not moved for the
    # timeout: dropped
    assert book.expire(START + 240_000_000, 0.9) == []
    assert [n for n, _ in book.expire(START + 240_000_000, 1.1)] == ['/b']
    assert book.dropped['/b'] == 'no progress for 1 s' and book.horizon_ns(START) == START + 250_000_000
    book.update('/b', P.RUNNING, START + 400_000_000, 1.2)     # a consumer timed out is not waited for again
    assert '/b' not in book.consumers
