"""The communicator: mpi4py's ``COMM_WORLD`` when pesph runs under ``mpiexec`` with mpi4py
installed (``pip install pesph[mpi]``), else a one-rank stand-in with the same methods, so that
every code path of :mod:`pesph.parallel` also runs (and is tested) without MPI.

Only the mpi4py methods pesph uses are provided by :class:`SerialComm`: ``rank``, ``size``,
``allreduce``, ``allgather``, ``bcast``, ``alltoall``, ``Barrier``, ``Abort``. Array exchanges go
through :func:`pesph.parallel.exchange.alltoallv`, which has its own one-rank path.
"""

from __future__ import annotations

import importlib.util
import os

_WORLD = None


def mpi_available() -> bool:
    """True when mpi4py can be imported (the ``mpi`` extra is installed)."""
    return importlib.util.find_spec("mpi4py") is not None


def launched_by_mpiexec() -> bool:
    """True when the process was started by an MPI launcher (MPICH's hydra, Open MPI, Slurm's
    PMI): then a second rank may exist and mpi4py must be initialised."""
    keys = ("PMI_RANK", "PMI_SIZE", "PMIX_RANK", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS",
            "HYDRA_CONTROL_FD", "PMI_FD")
    return any(k in os.environ for k in keys)


class SerialComm:
    """One rank, no MPI: the collective operations of a communicator of size 1."""

    rank = 0
    size = 1

    def Get_rank(self) -> int:  # noqa: N802 (mpi4py's name)
        return 0

    def Get_size(self) -> int:  # noqa: N802
        return 1

    def allreduce(self, value, op=None):
        return value

    def allgather(self, value):
        return [value]

    def gather(self, value, root=0):
        return [value]

    def bcast(self, value, root=0):
        return value

    def alltoall(self, values):
        return list(values)

    def Barrier(self) -> None:  # noqa: N802
        return None

    def Abort(self, code: int = 1) -> None:  # noqa: N802
        raise SystemExit(code)


def world():
    """The run's communicator: mpi4py's COMM_WORLD under an MPI launcher (when mpi4py is
    installed), else :class:`SerialComm`. ``PESPH_NO_MPI=1`` forces the serial stand-in."""
    global _WORLD
    if _WORLD is None:
        # Not started by a launcher: no MPI_Init (initialising the MPI library costs ~13 MB of
        # resident memory and its start-up time in a serial run).
        if os.environ.get("PESPH_NO_MPI") == "1" or not mpi_available() or not launched_by_mpiexec():
            _WORLD = SerialComm()
        else:
            from mpi4py import MPI

            _WORLD = MPI.COMM_WORLD
    return _WORLD


def is_serial(comm) -> bool:
    return comm is None or isinstance(comm, SerialComm) or comm.Get_size() == 1


def sum_op(comm):
    """The MPI sum operation for ``comm`` (None for the stand-in, which ignores it)."""
    if isinstance(comm, SerialComm):
        return None
    from mpi4py import MPI

    return MPI.SUM


def allreduce_array(comm, array, op: str = "sum"):
    """Element-wise sum, min or max of a NumPy array over the ranks (a new array)."""
    import numpy as np

    array = np.ascontiguousarray(array)
    if is_serial(comm):
        return array.copy()
    from mpi4py import MPI

    out = np.empty_like(array)
    comm.Allreduce(array, out, op={"sum": MPI.SUM, "min": MPI.MIN, "max": MPI.MAX}[op])
    return out


def collective(comm, fn, *args, **kwargs):
    """Run ``fn`` on every rank; if it raises a :class:`~pesph.errors.PesphError` on any rank,
    raise that error (the lowest failing rank's) on every rank, so that no rank is left waiting
    in a later collective call; the error raised is marked ``on_every_rank = True`` (the run
    driver stops cleanly on such errors and aborts every rank on others). Other exceptions are
    bugs and propagate as they are."""
    import pickle

    from pesph.errors import PesphError

    try:
        result, failure = fn(*args, **kwargs), None
    except PesphError as exc:
        if is_serial(comm):
            raise
        try:
            failure = (pickle.dumps(exc), str(exc))
        except Exception:  # an error type that does not pickle: its message
            failure = (None, str(exc))
        result = None
    if is_serial(comm):
        return result
    failures = [f for f in comm.allgather(failure) if f is not None]
    if failures:
        data, message = failures[0]
        try:
            exc = pickle.loads(data) if data is not None else PesphError(message)
        except Exception:
            exc = PesphError(message)
        exc.on_every_rank = True
        raise exc
    return result
