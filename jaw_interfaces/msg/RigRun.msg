# A running rig announces itself (latched) on rig/run: a second rig that finds another one on
# the same topics refuses to start, naming it.
uint64 run_id                # random id of the run, also carried by the lockstep messages (1)
int64 created_unix_ns        # wall-clock time the rig process began (ns since the epoch)
int32 pid                    # its process id (1)
string host                  # its host name
string fully_qualified_namespace   # the namespace of its nodes, e.g. "/" or "/rig2"
string bag_path              # the bag it records ("" = none)
