# recorder parameters, SI units; defaults are the paper's rig.
recorder:
  ros__parameters:
    client_timeout_s: 5.0  # close the bag (session_end client_lost) when the session's client has been gone from the graph this long; [0.5, 3600] s
    bag_root: bags  # directory that receives one bag directory per session; a string
    topic_regex: ^/nbvs/  # topics to record (Python regex on the full name); a string
    chunk_size_bytes: 2097152  # MCAP chunk size: a crash loses at most one; [4096, 1.07374e+09] B
    discovery_period_s: 1.0  # how often to look for new topics; [0.05, 60] s
    flush_period_s: 0.1  # close an open chunk after this long without new data; [0.05, 60] s
    drain_s: 10.0  # after a session's end event, keep recording queued blocks up to this long; [0, 600] s
