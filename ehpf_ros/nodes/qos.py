"""The QoS profiles the nodes share, chosen once (see each profile's comment)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# State a late joiner needs (the walls, the evolved and proven paths): the last one is kept.
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

SENSOR_QUEUE_DEPTH = 5  # messages, as rclpy's qos_profile_sensor_data


def sensor_stream(depth: int = SENSOR_QUEUE_DEPTH, reliable: bool = False) -> QoSProfile:
    """
    Return a sensor QoS (volatile, the last ``depth`` messages): best effort unless reliable.

    Subscribers take best effort, which matches a publisher of either kind and never has a lost
    message sent again: a late reading is worth less than the next one. A publisher offers
    ``reliable`` (REP 2003), so that every subscriber matches it and each one chooses for itself;
    a subscriber that must not lose a message (the planner in lockstep, whose every answer the
    simulator waits for) takes ``reliable`` too.
    """
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=DurabilityPolicy.VOLATILE)


# What a sensor publishes with (REP 2003: reliable, so both kinds of subscriber match).
SENSOR_SOURCE = sensor_stream(reliable=True)
