"""Exceptions of the Python client: a gRPC status turned into something a user can act on."""

from __future__ import annotations


class ShearjamError(Exception):
    """A call failed. `code` is the gRPC status name (e.g. "INVALID_ARGUMENT"), `details` the
    daemon's message, `hint` what to do about it."""

    code = "UNKNOWN"

    def __init__(self, details: str, *, code: str | None = None, hint: str = ""):
        self.details = details
        if code is not None:
            self.code = code
        self.hint = hint
        super().__init__(f"{self.code}: {details}" + (f" ({hint})" if hint else ""))


class InvalidArgument(ShearjamError):
    code = "INVALID_ARGUMENT"


class NotFound(ShearjamError):
    code = "NOT_FOUND"


class ServerUnavailable(ShearjamError):
    code = "UNAVAILABLE"


class Unauthenticated(ShearjamError):
    code = "UNAUTHENTICATED"


class JobFailed(ShearjamError):
    """A job ended FAILED or CANCELLED while the client waited for it."""

    code = "JOB_FAILED"

    def __init__(self, job: dict):
        self.job = job
        super().__init__(f"job {job.get('id')} ended {job.get('state')}: {job.get('error') or 'no error message'}")


_BY_CODE = {c.code: c for c in (InvalidArgument, NotFound, ServerUnavailable, Unauthenticated)}

_HINTS = {
    "UNAVAILABLE": "is shearjamd running and listening there? start it with `shearjamd --listen ADDRESS` "
                   "or check --server",
    "UNAUTHENTICATED": "pass the daemon's bearer token (Client(token=...) / --token)",
    "NOT_FOUND": "list the existing ids with Client.list_jobs() / `shearjam list`",
    "DEADLINE_EXCEEDED": "the daemon did not answer in time; raise the timeout",
    "RESOURCE_EXHAUSTED": "the request exceeds a limit of the daemon (see Client.server_info())",
    "FAILED_PRECONDITION": "wait for the job to finish (Client.wait(job_id))",
}


def from_rpc_error(e) -> ShearjamError:
    """Maps a grpc.RpcError to a ShearjamError subclass."""
    try:
        code = e.code().name
        details = e.details() or str(e)
    except Exception:  # not a call error (e.g. a channel-level failure)
        code, details = "UNKNOWN", str(e)
    cls = _BY_CODE.get(code, ShearjamError)
    return cls(details, code=code, hint=_HINTS.get(code, ""))
