"""Collective assertions for the scripts run under mpiexec: every rank reports, all agree."""


def collective_result(comm, errors, ok_message):
    """Gather every rank's error list; rank 0 prints them (or ``ok_message``).

    Returns the exit status, the same on every rank, so one failing rank can never leave the
    others waiting for it.
    """
    report = comm.allgather(errors)
    failed = [f"rank {r}: {e}" for r, errs in enumerate(report) for e in errs]
    if comm.Get_rank() == 0:
        print("\n".join(failed) if failed else ok_message)
    return 1 if failed else 0
