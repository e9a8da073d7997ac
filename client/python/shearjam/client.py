"""`Client`: the verbs of the shearjam.v1 API with plain-Python results.

Thin by design: every decision (validation, deduplication, classification) is the daemon's; this
module only builds requests, turns replies into dicts / numpy arrays and gRPC errors into
`ShearjamError`s. Messages become dicts with the proto field names; enums become their short
names ("SUCCEEDED", "OSCILLATION", "J"); unset `optional` fields become None; ids stay ints.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import time
import warnings
from typing import Any, Iterable, Iterator, Mapping, Sequence

import grpc
import numpy as np
from google.protobuf import json_format
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import Message

from shearjam.v1 import shearjam_pb2 as pb
from shearjam.v1 import shearjam_pb2_grpc as pb_grpc

from .errors import JobFailed, ShearjamError, from_rpc_error

# The CLI probes the same address and honours the same variable (client/cli/connection.cc), so that
# a script and the CLI agree on which daemon is "the default one"; tests on a shared machine move it.
DEFAULT_ADDRESS = os.environ.get("SHEARJAM_DEFAULT_SERVER") or "127.0.0.1:50051"
TERMINAL_STATES = ("SUCCEEDED", "FAILED", "CANCELLED")

# ------------------------------------------------------------------ message <-> dict


def _enum_prefix(enum_desc) -> str:
    # JobState -> "JOB_STATE_", nested JobEvent.Type -> "TYPE_"
    return re.sub(r"(?<!^)(?=[A-Z])", "_", enum_desc.name).upper() + "_"


def _enum_short(enum_desc, number: int) -> str:
    v = enum_desc.values_by_number.get(number)
    if v is None:
        return str(number)
    prefix = _enum_prefix(enum_desc)
    return v.name[len(prefix):] if v.name.startswith(prefix) else v.name


def _enum_number(enum_desc, value: str | int) -> int:
    if isinstance(value, int):
        return value
    name = value.upper()
    prefix = _enum_prefix(enum_desc)
    for cand in (name, prefix + name):
        if cand in enum_desc.values_by_name:
            return enum_desc.values_by_name[cand].number
    allowed = [_enum_short(enum_desc, v.number) for v in enum_desc.values if v.number != 0]
    raise ValueError(f"{enum_desc.name} = {value!r} is not one of {allowed}")


def _value(field: FieldDescriptor, v: Any) -> Any:
    if field.type == FieldDescriptor.TYPE_MESSAGE:
        return to_dict(v)
    if field.type == FieldDescriptor.TYPE_ENUM:
        return _enum_short(field.enum_type, v)
    return v


def to_dict(msg: Message) -> dict:
    """A message as a dict: every field present (unset optional scalars as None, only the set
    member of a real oneof), nested messages as dicts, repeated fields as lists."""
    out: dict[str, Any] = {}
    for field in msg.DESCRIPTOR.fields:
        oneof = field.containing_oneof
        real_oneof = oneof is not None and not (len(oneof.fields) == 1 and oneof.name == "_" + field.name)
        if real_oneof:
            if msg.WhichOneof(oneof.name) != field.name:
                continue
        v = getattr(msg, field.name)
        if field.label == FieldDescriptor.LABEL_REPEATED:
            out[field.name] = [_value(field, x) for x in v]
        elif field.has_presence and field.type != FieldDescriptor.TYPE_MESSAGE and not real_oneof \
                and not msg.HasField(field.name):
            out[field.name] = None
        else:
            out[field.name] = _value(field, v)
    return out


def _column(field: FieldDescriptor, values: list) -> np.ndarray:
    """One results column: unset numbers as NaN, unset flags as False."""
    if field.type == FieldDescriptor.TYPE_BOOL:
        return np.array([bool(v) for v in values], dtype=bool)
    if field.type in (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT):
        return np.array([np.nan if v is None else float(v) for v in values], dtype=float)
    return np.array(values)


def _drop_none(d: Mapping[str, Any]) -> dict:
    return {k: v for k, v in d.items() if v is not None}


def _message(cls, value: Any) -> Message:
    """A message from a message, a dict in protobuf's JSON mapping (proto field names or
    lowerCamelCase), or None (an empty message)."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        try:
            return json_format.ParseDict(dict(value), cls())
        except json_format.ParseError as e:
            raise ShearjamError(f"bad {cls.DESCRIPTOR.name}: {e}", code="INVALID_ARGUMENT") from None
    raise TypeError(f"expected a {cls.DESCRIPTOR.name} or a dict, got {type(value).__name__}")


def _range(value: Any) -> pb.Range:
    """A Range from None (open), a number (exact), a (min, max) pair (None = open side) or a dict."""
    if value is None:
        return pb.Range()
    if isinstance(value, Mapping):
        return pb.Range(**_drop_none(value))
    if isinstance(value, (int, float)):
        return pb.Range(min=float(value), max=float(value))
    lo, hi = value
    return pb.Range(**_drop_none({"min": lo, "max": hi}))


def _state_ref(ref: Any) -> pb.StateRef:
    """A StateRef from a state id (int), {"state_id"|"prepared"|"job_final": ...} or a
    (preparation_job_id, phi) pair."""
    if isinstance(ref, pb.StateRef):
        return ref
    if isinstance(ref, int):
        return pb.StateRef(state_id=ref)
    if isinstance(ref, tuple) and len(ref) == 2:
        return pb.StateRef(prepared=pb.FromPreparation(job_id=int(ref[0]), phi=float(ref[1])))
    return _message(pb.StateRef, ref)


# ------------------------------------------------------------------ the client


class Client:
    """A connection to a shearjamd daemon.

    address: "host:port" (default 127.0.0.1:50051). token: bearer token sent as
    `authorization: Bearer <token>` on every call. tls_ca: PEM file of the CA that signed the
    daemon's certificate (turns TLS on); tls_cert/tls_key: a client certificate for mutual TLS.
    timeout: deadline in seconds of each unary call (streams run until they end).
    options: extra gRPC channel arguments, e.g. [("grpc.max_receive_message_length", 1 << 28)].
    """

    def __init__(self, address: str = DEFAULT_ADDRESS, *, token: str | None = None, tls_ca: str | None = None,
                 tls_cert: str | None = None, tls_key: str | None = None, timeout: float = 30.0,
                 channel: grpc.Channel | None = None, options: Sequence[tuple[str, Any]] = ()):
        self.address = address
        self.timeout = timeout
        self._metadata = (("authorization", f"Bearer {token}"),) if token else ()
        # States of large N come back in one message: allow more than gRPC's 4 MiB default.
        opts = [("grpc.max_receive_message_length", 256 << 20), *options]
        if channel is not None:
            self._channel = channel
        elif tls_ca or tls_cert:
            def read(p):
                with open(p, "rb") as f:
                    return f.read()
            creds = grpc.ssl_channel_credentials(
                root_certificates=read(tls_ca) if tls_ca else None,
                private_key=read(tls_key) if tls_key else None,
                certificate_chain=read(tls_cert) if tls_cert else None)
            self._channel = grpc.secure_channel(address, creds, options=opts)
        else:
            self._channel = grpc.insecure_channel(address, options=opts)
        self._stub = pb_grpc.ShearJamStub(self._channel)

    # -- plumbing

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _call(self, name: str, request: Message, timeout: float | None = None):
        try:
            return getattr(self._stub, name)(request, timeout=timeout or self.timeout, metadata=self._metadata)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None

    def _pages(self, name: str, request: Message, field: str) -> Iterator[Message]:
        """The items in `field` of every page of a paged List call, in order (next_page_token)."""
        while True:
            resp = self._call(name, request)
            yield from getattr(resp, field)
            if not resp.next_page_token:
                return
            request.page_token = resp.next_page_token

    def _stream(self, name: str, request: Message, timeout: float | None = None) -> Iterator[Message]:
        call = getattr(self._stub, name)(request, timeout=timeout, metadata=self._metadata)
        try:
            for msg in call:
                yield msg
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        finally:
            call.cancel()  # the consumer stopped early: let the daemon free the stream now

    def ping(self, timeout: float = 2.0) -> bool:
        """True when a daemon answers at the address within `timeout` seconds."""
        try:
            self._stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=timeout, metadata=self._metadata)
            return True
        except grpc.RpcError:
            return False

    def server_info(self) -> dict:
        return to_dict(self._call("GetServerInfo", pb.GetServerInfoRequest()))

    # -- submitting

    def submit(self, spec: Mapping | pb.JobSpec, *, priority: int = 0, depends_on: Sequence[int] = (),
               force_rerun: bool = False) -> dict:
        """Submits a JobSpec given as a message or a dict in protobuf's JSON mapping, e.g.
        {"sweep": {"preparation": {"n": 64}, "phis": [0.8], ...}}. Returns the job as a dict, with
        "deduplicated": True when an earlier identical job was returned instead, and "warnings": what
        the spec asks beyond docs/VALIDATION.md's validated range (each also issued as a
        warnings.warn, e.g. a peak strain rate gamma0_I omega above 1e-2)."""
        req = pb.SubmitJobRequest(spec=_message(pb.JobSpec, spec), priority=priority,
                                  depends_on=list(depends_on), force_rerun=force_rerun)
        resp = self._call("SubmitJob", req)
        job = to_dict(resp.job)
        job["deduplicated"] = resp.deduplicated
        job["warnings"] = list(resp.warnings)
        for w in resp.warnings:
            warnings.warn(w, stacklevel=2)
        return job

    @staticmethod
    def preparation_spec(n: int, phi_targets: Sequence[float] = (), *, seed: int | None = None,
                         phi_initial: float | None = None, dphi: float | None = None,
                         temperature_threshold: float | None = None, max_relax_steps: int | None = None,
                         check_interval: int | None = None, force_balance_tolerance: float | None = None,
                         minimize_placement: bool | None = None, mu: float | None = None,
                         contact: Mapping | None = None, engine: Mapping | None = None) -> dict:
        contact = dict(contact or {})
        if mu is not None:
            contact["mu"] = mu
        return _drop_none({
            "n": n, "phi_targets": [float(p) for p in phi_targets], "seed": seed, "phi_initial": phi_initial,
            "dphi": dphi, "temperature_threshold": temperature_threshold, "max_relax_steps": max_relax_steps,
            "check_interval": check_interval, "force_balance_tolerance": force_balance_tolerance,
            "minimize_placement": minimize_placement, "contact": contact or None, "engine": dict(engine) if engine else None,
        })

    def submit_preparation(self, n: int, phi_targets: Sequence[float], *, priority: int = 0,
                           force_rerun: bool = False, **params) -> dict:
        """A compression of n disks yielding a prepared state at every phi in phi_targets.
        params: seed, phi_initial, dphi, temperature_threshold, max_relax_steps, check_interval,
        force_balance_tolerance, minimize_placement, mu, contact (dict), engine (dict)."""
        spec = {"preparation": self.preparation_spec(n, phi_targets, **params)}
        return self.submit(spec, priority=priority, force_rerun=force_rerun)

    def submit_oscillation(self, *, state_id: int | None = None, preparation: tuple[int, float] | None = None,
                           gamma0_initial: float | None = None, gamma0_probe: float | None = None,
                           omega: float | None = None, theta: float | None = None,
                           cycles_initial: int | None = None, cycles_probe: int | None = None,
                           samples_per_cycle: int | None = None, drift_tolerance: float | None = None,
                           max_cycles_probe: int | None = None, priority: int = 0,
                           depends_on: Sequence[int] = (), force_rerun: bool = False) -> dict:
        """Oscillatory shear from a stored state (state_id) or from the state a preparation job
        produces at phi (preparation=(job_id, phi)). drift_tolerance, max_cycles_probe: more
        probe cycles while the result is unconverged (docs/MODEL.md §8)."""
        if (state_id is None) == (preparation is None):
            raise ShearjamError("give exactly one of state_id or preparation=(job_id, phi)", code="INVALID_ARGUMENT")
        osc = _drop_none({"gamma0_initial": gamma0_initial, "gamma0_probe": gamma0_probe, "omega": omega,
                          "theta": theta, "cycles_initial": cycles_initial, "cycles_probe": cycles_probe,
                          "samples_per_cycle": samples_per_cycle, "drift_tolerance": drift_tolerance,
                          "max_cycles_probe": max_cycles_probe})
        if state_id is not None:
            osc["state_id"] = state_id
        else:
            osc["preparation"] = {"job_id": int(preparation[0]), "phi": float(preparation[1])}
        return self.submit({"oscillation": osc}, priority=priority, depends_on=depends_on, force_rerun=force_rerun)

    def submit_sweep(self, n: int, phis: Sequence[float], gamma0_initials: Sequence[float],
                     thetas: Sequence[float] = (0.0,), *, gamma0_probe: float | None = None,
                     omega: float | None = None, cycles_initial: int | None = None,
                     cycles_probe: int | None = None, samples_per_cycle: int | None = None,
                     drift_tolerance: float | None = None, max_cycles_probe: int | None = None,
                     seeds: Sequence[int] | None = None,
                     priority: int = 0, force_rerun: bool = False, **preparation) -> dict:
        """A sweep over phis x gamma0_initials x thetas from one compression of n disks.
        preparation: seed, phi_initial, dphi, temperature_threshold, mu, contact, engine, ...
        seeds: placement seeds as an axis (instead of seed): one compression per seed and the same
        grid on each; ensemble() and results_array(..., ensemble=True) combine them
        (docs/MODEL.md §10)."""
        spec = {"sweep": {
            "preparation": self.preparation_spec(n, (), **preparation),
            "phis": [float(p) for p in phis],
            "gamma0_initials": [float(g) for g in gamma0_initials],
            "thetas": [float(t) for t in thetas],
            "oscillation": _drop_none({"gamma0_probe": gamma0_probe, "omega": omega,
                                       "cycles_initial": cycles_initial, "cycles_probe": cycles_probe,
                                       "samples_per_cycle": samples_per_cycle,
                                       "drift_tolerance": drift_tolerance, "max_cycles_probe": max_cycles_probe}),
        }}
        if seeds is not None:
            spec["sweep"]["seeds"] = {"values": [int(x) for x in seeds]}
        return self.submit(spec, priority=priority, force_rerun=force_rerun)

    # -- jobs

    def get_job(self, job_id: int) -> dict:
        return to_dict(self._call("GetJob", pb.GetJobRequest(job_id=job_id)))

    show = get_job

    def list_jobs(self, *, states: Iterable[str] = (), kinds: Iterable[str] = (), parent_id: int = 0,
                  page_size: int = 100) -> list[dict]:
        """Every job matching the filters (all pages), ascending id. states: e.g. ["RUNNING"];
        kinds: e.g. ["SWEEP"]."""
        req = pb.ListJobsRequest(states=[_enum_number(pb.JobState.DESCRIPTOR, s) for s in states],
                                 kinds=[_enum_number(pb.JobKind.DESCRIPTOR, k) for k in kinds],
                                 parent_id=parent_id, page_size=page_size)
        return [to_dict(j) for j in self._pages("ListJobs", req, "jobs")]

    def cancel(self, job_id: int) -> dict:
        return to_dict(self._call("CancelJob", pb.CancelJobRequest(job_id=job_id)))

    def set_priority(self, job_id: int, priority: int) -> dict:
        """Reorders the queue: a QUEUED job (a sweep: with its queued points) gets `priority`
        (-1000..1000, higher runs first). A running or finished job raises ShearjamError with code
        FAILED_PRECONDITION; its priority stays. Returns the job after the change."""
        try:
            return to_dict(self._call("SetPriority", pb.SetPriorityRequest(job_id=job_id, priority=priority)))
        except ShearjamError as e:
            if e.code != "FAILED_PRECONDITION":
                raise
            # The generic hint says to wait for the job, which would not help here.
            raise ShearjamError(e.details, code=e.code, hint="only queued jobs take a priority; "
                                "list_jobs(states=['QUEUED']) lists them") from None

    def watch(self, job_id: int, timeout: float | None = None) -> Iterator[dict]:
        """Events of a job: {"type": "SNAPSHOT"|"STATE_CHANGED"|"PROGRESS", "job": {...}} until the
        job reaches a terminal state."""
        for ev in self._stream("WatchJob", pb.WatchJobRequest(job_id=job_id), timeout):
            yield to_dict(ev)

    def wait(self, job_id: int, timeout: float | None = None, *, raise_on_failure: bool = True) -> dict:
        """Blocks until the job is terminal; returns it. Raises JobFailed when it FAILED or was
        CANCELLED (unless raise_on_failure=False)."""
        job = None
        for ev in self.watch(job_id, timeout):
            job = ev["job"]
        if job is None or job["state"] not in TERMINAL_STATES:
            job = self.get_job(job_id)
        if raise_on_failure and job["state"] != "SUCCEEDED":
            raise JobFailed(job)
        return job

    # -- loops

    def stream_loop(self, job_id: int, from_seq: int = 0, *, replay_only: bool = False,
                    timeout: float | None = None) -> Iterator[dict]:
        """σ(γ) samples of an oscillation job, {"seq", "cycle", "t", "gamma", "shear_stress",
        "pressure"}: the stored ones from from_seq, then (unless replay_only) the live ones until the
        job ends. Gap-free: resume an interrupted stream with from_seq = last seq + 1."""
        req = pb.StreamLoopRequest(job_id=job_id, from_seq=from_seq, replay_only=replay_only)
        for s in self._stream("StreamLoop", req, timeout):
            yield {"seq": s.seq, "cycle": s.cycle, "t": s.t, "gamma": s.gamma, "shear_stress": s.shear_stress,
                   "pressure": s.pressure}

    def loop_array(self, job_id: int, from_seq: int = 0) -> dict[str, np.ndarray]:
        """The stored loop as arrays {"seq", "cycle", "t", "gamma", "shear_stress", "pressure"}."""
        rows = list(self.stream_loop(job_id, from_seq, replay_only=True))
        keys = ("seq", "cycle", "t", "gamma", "shear_stress", "pressure")
        types = (np.uint64, np.int32, float, float, float, float)
        return {k: np.array([r[k] for r in rows], dtype=t) for k, t in zip(keys, types)}

    # -- results

    def results(self, *, sweep_id: int = 0, phi: Any = None, gamma0_initial: Any = None, theta: Any = None,
                mu: Any = None, n: Any = None, omega: Any = None, include_cycles: bool = False,
                page_size: int = 1000) -> list[dict]:
        """Finished oscillation results as dicts (all pages). Each filter is None (any), a number
        (exact), a (min, max) pair or {"min":..., "max":...}."""
        req = pb.QueryResultsRequest(sweep_id=sweep_id, phi=_range(phi), gamma0_initial=_range(gamma0_initial),
                                     theta=_range(theta), mu=_range(mu), n=_range(n), omega=_range(omega),
                                     include_cycles=include_cycles, page_size=page_size)
        rows: list[dict] = []
        # Each row's "provenance" (docs/CLIENTS.md, "Provenance"): job_id, spec_hash, engine_version,
        # git_revision ("unknown" for a row stored before it was recorded), seed, canonical_spec
        # (JSON of the job's spec) and recorded.
        for r in self._pages("QueryResults", req, "rows"):
            d = to_dict(r)
            # The quality of a modulus (docs/MODEL.md §8): None for results stored before it
            # existed; stress_anisotropy is None where P is below its noise floor.
            if not r.HasField("quality"):
                d["quality"] = None
            rows.append(d)
        return rows

    def ensemble(self, sweep_id: int) -> dict:
        """A sweep's results combined over its seeds (docs/MODEL.md §10): {"rows": [{"phi",
        "gamma0_initial", "theta", "seeds", "job_ids", "storage_modulus": {"mean", "standard_error",
        "count"}, ..., "storage_below_noise": seeds flagged, ...}], "seeds", "points_finished",
        "points_total"}. A mean or standard error that does not exist (no seed, one seed) is None."""
        return to_dict(self._call("QueryEnsemble", pb.QueryEnsembleRequest(sweep_id=sweep_id)))

    def results_array(self, *, ensemble: bool = False, **filters) -> dict[str, np.ndarray]:
        """results() as one numpy array per column (cycles left out). The quality comes as
        quality_<field> columns (e.g. quality_storage_below_noise, quality_noise_floor), the
        provenance as provenance_<field> (provenance_spec_hash, provenance_engine_version,
        provenance_git_revision, provenance_seed, provenance_canonical_spec, ...); unset
        numbers (tau/P at a noise-level P, a drift with one probe cycle, an old result's quality)
        are NaN, unknown flags False.

        ensemble=True (needs sweep_id, no other filter): one row per point of the sweep over its
        seeds, each quantity as <name>_mean, <name>_standard_error (NaN with one seed) and
        <name>_count columns; seeds and job_ids as arrays of tuples."""
        if ensemble:
            if not filters.get("sweep_id") or set(filters) != {"sweep_id"}:
                raise ValueError("results_array(ensemble=True) needs sweep_id and no other filter "
                                 f"(got {sorted(filters)}): the ensemble is over one whole sweep")
            rows = self.ensemble(filters["sweep_id"])["rows"]
            out = {}
            for f in pb.EnsembleRow.DESCRIPTOR.fields:
                if f.message_type is not None:
                    for g in f.message_type.fields:
                        out[f"{f.name}_{g.name}"] = _column(g, [r[f.name].get(g.name) for r in rows])
                elif f.label == FieldDescriptor.LABEL_REPEATED:
                    col = np.empty(len(rows), dtype=object)
                    col[:] = [tuple(r[f.name]) for r in rows]
                    out[f.name] = col
                else:
                    out[f.name] = _column(f, [r[f.name] for r in rows])
            return out
        rows = self.results(**filters)
        out: dict[str, np.ndarray] = {}
        for f in pb.ResultRow.DESCRIPTOR.fields:
            if f.name == "cycles":
                continue
            if f.message_type is not None:
                for g in f.message_type.fields:
                    vals = [(r[f.name] or {}).get(g.name) for r in rows]
                    out[f"{f.name}_{g.name}"] = _column(g, vals)
            else:
                out[f.name] = _column(f, [r[f.name] for r in rows])
        return out

    def export_results(self, fmt: str = "csv", **filters) -> str:
        """results() as text: "csv" (the columns of results_array, the CLI's `results --csv`
        columns: quality_* and provenance_* included, unset values empty) or "json" (the rows as
        results() gives them, cycles only with include_cycles=True). Every row carries its
        provenance: spec hash, engine version, git revision, seed and canonical spec."""
        if fmt == "json":
            return json.dumps(self.results(**filters), indent=1)
        if fmt != "csv":
            raise ValueError(f"export_results: fmt = {fmt!r}, allowed: 'csv' or 'json'")
        rows = self.results(**filters)
        names: list[str] = []
        for f in pb.ResultRow.DESCRIPTOR.fields:
            if f.name == "cycles":
                continue
            if f.message_type is not None:
                names += [f"{f.name}_{g.name}" for g in f.message_type.fields]
            else:
                names.append(f.name)
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        w.writerow(names)
        for r in rows:
            cells = []
            for f in pb.ResultRow.DESCRIPTOR.fields:
                if f.name == "cycles":
                    continue
                if f.message_type is not None:
                    sub = r[f.name] or {}
                    cells += [sub.get(g.name) for g in f.message_type.fields]
                else:
                    cells.append(r[f.name])
            w.writerow(["" if v is None else int(v) if isinstance(v, bool) else repr(v) if isinstance(v, float) else v
                        for v in cells])
        return out.getvalue()

    def phase_diagram(self, sweep_id: int, *, storage_modulus_threshold: float | None = None,
                      viscosity_threshold: float | None = None, sj_gamma0_initial: float | None = None,
                      sj_theta: float | None = None) -> dict:
        """The sweep's classification: {"labels": [{"phi", "gamma0_initial", "phase": "J"|"SJ"|"F"|
        "UJ", "storage_modulus_zero", "storage_modulus_zero_below_noise", "unconverged"}],
        "dst": [{"phi", "theta", "gamma_dst"}], "thresholds": [...],
        "points_finished", "points_total"} — ready for shearjam.plot.plot_phase_diagram."""
        req = pb.GetPhaseDiagramRequest(sweep_id=sweep_id, **_drop_none({
            "storage_modulus_threshold": storage_modulus_threshold, "viscosity_threshold": viscosity_threshold,
            "sj_gamma0_initial": sj_gamma0_initial, "sj_theta": sj_theta}))
        d = to_dict(self._call("GetPhaseDiagram", req))
        for label in d["labels"]:
            label["phase_enum"] = label["phase"]
            label["phase"] = label["name"]
        # Over an ensemble of seeds (docs/MODEL.md §10): each cell's most frequent phase as "J" etc.
        # (so that plot_phase_diagram takes cells as labels), its counts, and "text": "J 5/5".
        for cell in d["cells"]:
            cell["phase_enum"] = cell["most"]
            cell["phase"] = cell["text"].split()[0]
        return d

    def follow_phase_diagram(self, sweep_id: int, timeout: float | None = None, **thresholds) -> Iterator[dict]:
        """The phase diagram of a sweep each time more of its points have finished, then once
        more when the sweep has ended (the last one is final). Driven by the sweep's WatchJob
        stream, not by polling. thresholds: as phase_diagram()."""
        shown = None
        for ev in self._stream("WatchJob", pb.WatchJobRequest(job_id=sweep_id), timeout):
            if ev.job.kind != pb.JOB_KIND_SWEEP:
                raise ValueError(f"follow_phase_diagram: job {sweep_id} is not a sweep")
            if ev.job.state in (pb.JOB_STATE_SUCCEEDED, pb.JOB_STATE_FAILED, pb.JOB_STATE_CANCELLED):
                break
            d = self.phase_diagram(sweep_id, **thresholds)
            if d["points_finished"] != shown:
                shown = d["points_finished"]
                yield d
        yield self.phase_diagram(sweep_id, **thresholds)

    # -- transitions by bisection

    def bisect(self, preparation_job_id: int, transition: str, lo: float, hi: float, *,
               resolution: float | None = None, gamma0_initial: float = 0.0, phi: float = 0.0,
               theta: float = 0.0, storage_modulus_threshold: float | None = None,
               viscosity_threshold: float | None = None, priority: int = 0, timeout: float | None = None,
               **oscillation) -> dict:
        """Locates phi_th(gamma0_I, theta) (transition="PHI_TH": bisection in phi, needs
        gamma0_initial) or gamma_DST(phi, theta) ("GAMMA_DST": in log gamma0_I, needs phi) within
        [lo, hi] (docs/MODEL.md §11). Every probe is an ordinary oscillation job from the
        preparation's states (deduplicated: probes run before are reused); this waits for them.
        oscillation: omega, cycles_initial, cycles_probe, gamma0_probe, ... Returns the final
        BisectResponse: {"value", "error", "lo", "hi", "probes": [...], "probes_needed",
        "grid_points", "preparations"}. Raises InvalidArgument for a bracket that does not straddle
        the transition (naming lo, hi) and JobFailed when a probe fails."""
        req = pb.BisectRequest(preparation_job_id=preparation_job_id,
                               transition=_enum_number(pb.Transition.DESCRIPTOR, transition),
                               lo=float(lo), hi=float(hi), gamma0_initial=float(gamma0_initial), phi=float(phi),
                               theta=float(theta), priority=priority,
                               oscillation=_message(pb.OscillationParams, _drop_none(oscillation)),
                               **_drop_none({"resolution": resolution,
                                             "storage_modulus_threshold": storage_modulus_threshold,
                                             "viscosity_threshold": viscosity_threshold}))
        while True:
            resp = self._call("Bisect", req)
            if resp.done:
                return to_dict(resp)
            for job_id in resp.pending:
                self.wait(job_id, timeout)

    # -- states

    def get_state(self, ref: Any, *, lammps: bool = False, dump: bool = False) -> dict:
        """A stored state: {"info": {...}, "native": bytes}; with lammps=True
        {"info": {...}, "lammps_data": str} (a LAMMPS data file); with dump=True
        {"info": {...}, "lammps_dump": str} (one LAMMPS dump frame, which OVITO reads).
        ref: a state id, (prep_job_id, phi), {"job_final": job_id} or {"prepared": {"job_id":..., "phi":...}}."""
        if lammps and dump:
            raise ValueError("get_state: lammps=True and dump=True exclude each other")
        fmt = pb.STATE_FORMAT_LAMMPS_DUMP if dump else pb.STATE_FORMAT_LAMMPS_DATA if lammps else pb.STATE_FORMAT_NATIVE
        resp = self._call("GetState", pb.GetStateRequest(state=_state_ref(ref), format=fmt))
        out = {"info": to_dict(resp.info)}
        if dump:
            out["lammps_dump"] = resp.lammps_dump
        elif lammps:
            out["lammps_data"] = resp.lammps_data
        else:
            out["native"] = resp.native
        return out

    def list_states(self, job_id: int = 0) -> list[dict]:
        req = pb.ListStatesRequest(job_id=job_id)
        return [to_dict(s) for s in self._pages("ListStates", req, "states")]

    def import_state(self, lammps_data: str, *, name: str = "", shear_rate: float = 0.0,
                     contact: Mapping | None = None, engine: Mapping | None = None) -> dict:
        """Imports a LAMMPS data file's text (atom_style sphere, 2D) as a prepared state; returns its info."""
        req = pb.ImportStateRequest(lammps_data=lammps_data, name=name, shear_rate=shear_rate,
                                    contact=_message(pb.ContactParams, contact),
                                    engine=_message(pb.EngineParams, engine))
        return to_dict(self._call("ImportState", req).info)

    def force_chains(self, ref: Any) -> dict:
        """A force-chain snapshot as arrays, ready for shearjam.plot.plot_force_chains:
        {"info", "id", "positions" (N, 2) wrapped into the Lees–Edwards box, "diameters",
        "box", "gamma", "contacts": {"i", "j" (indices into positions), "force" |F|, "fn", "ft"}}."""
        resp = self._call("GetForceChains", pb.GetForceChainsRequest(state=_state_ref(ref)))
        info = to_dict(resp.info)
        box, gamma = float(info["box_side"]), float(info["strain"])
        x = np.array(resp.x, dtype=float)
        y = np.array(resp.y, dtype=float)
        # Into [0, L)^2 through the Lees–Edwards images (MODEL.md §5): crossing the top shifts x by -gamma L.
        k = np.floor(y / box) if box > 0 else np.zeros_like(y)
        y = y - k * box
        x = np.mod(x - k * gamma * box, box) if box > 0 else x
        ids = np.array(resp.id, dtype=np.int64)
        index = {int(v): i for i, v in enumerate(ids)}
        try:
            ci = np.array([index[c.id_i] for c in resp.contacts], dtype=int)
            cj = np.array([index[c.id_j] for c in resp.contacts], dtype=int)
        except KeyError as e:
            raise ShearjamError(f"force chains: contact names disk id {e} that is not in the snapshot",
                                code="DATA_LOSS") from None
        fn = np.array([c.fn for c in resp.contacts], dtype=float)
        ft = np.array([c.ft for c in resp.contacts], dtype=float)
        return {"info": info, "id": ids, "positions": np.stack([x, y], axis=1) if len(x) else np.zeros((0, 2)),
                "diameters": np.array(resp.diameter, dtype=float), "box": box, "gamma": gamma,
                "contacts": {"i": ci, "j": cj, "fn": fn, "ft": ft, "force": np.hypot(fn, ft)}}


def wait_for_server(address: str, timeout: float = 10.0, **kwargs) -> Client:
    """A Client once a daemon answers at address; raises ServerUnavailable after timeout seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        # A fresh channel per try (see LocalDaemon.start: gRPC's reconnect backoff).
        c = Client(address, options=[("grpc.use_local_subchannel_pool", 1)], **kwargs)
        if c.ping(timeout=min(1.0, max(0.05, deadline - time.monotonic()))):
            c.close()
            return Client(address, **kwargs)
        c.close()
        time.sleep(0.05)
    from .errors import ServerUnavailable
    raise ServerUnavailable(f"no shearjamd answered at {address} within {timeout:g} s",
                            hint="start it with `shearjamd --listen ADDRESS` or check the address")


__all__ = ["Client", "DEFAULT_ADDRESS", "TERMINAL_STATES", "to_dict", "wait_for_server"]
