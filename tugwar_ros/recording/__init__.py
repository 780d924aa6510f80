"""The recording stack: MCAP writer and reader, crash recovery, message schemas, QoS and metadata.

``writer`` (chunked, indexed, crash-safe MCAP files), ``reader`` (summary, streamed messages,
metadata, attachments), ``recover`` (rewrite a damaged or unfinished file, resynchronizing past
damage), ``schema`` (ros2msg schema text), ``qos`` (offered QoS profiles as rosbag2 writes them),
``metadata`` (what a recording saves about its run) and ``rosbag2`` (rosbag2's own metadata record).
"""

MAX_TOPICS = 1000  # topics one recorder records and one replay publishes, at most (the live view forwards as many)
