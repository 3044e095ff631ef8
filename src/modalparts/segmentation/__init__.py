"""Parts from the modes (Secs. 5-6): clustering and its count, locally optimized fields,
boundary optimization, the hierarchy, and what this project adds to them (the crease cuts,
the local thickness they are judged by, and the merge that makes the automatic count)."""
