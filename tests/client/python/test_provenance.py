"""Provenance of every result (issue 13 item 6; docs/CLIENTS.md, "Provenance"): rows and
results_array carry the spec hash (the job's deduplication key), engine version, git revision,
seed and canonical spec; the CSV and JSON exports carry them; the LAMMPS data file has them in its
comments."""

import csv
import io
import json

from google.protobuf import json_format

from shearjam.v1 import shearjam_pb2 as pb


def test_rows_arrays_and_exports_carry_the_provenance(client, sweep):
    info = client.server_info()
    rows = client.results(sweep_id=sweep["id"])
    assert rows
    for r in rows:
        p = r["provenance"]
        job = client.get_job(r["job_id"])
        assert p["recorded"] is True
        assert p["job_id"] == r["job_id"]
        assert p["seed"] == 7 == r["seed"]
        assert p["spec_hash"] == job["spec_hash"]
        assert p["engine_version"] == info["engine_version"]
        assert p["git_revision"]  # the build's revision, or "unknown" outside a git checkout
        # The canonical spec parses back to the job's spec.
        spec = json_format.Parse(p["canonical_spec"], pb.JobSpec())
        assert spec.oscillation.preparation.job_id == job["spec"]["oscillation"]["preparation"]["job_id"]
        assert spec.oscillation.gamma0_initial == r["gamma0_initial"]
        assert job["provenance"] == p

    cols = client.results_array(sweep_id=sweep["id"])
    assert list(cols["provenance_seed"]) == [7] * len(rows)
    assert list(cols["provenance_spec_hash"]) == [r["provenance"]["spec_hash"] for r in rows]

    table = list(csv.DictReader(io.StringIO(client.export_results(sweep_id=sweep["id"]))))
    assert len(table) == len(rows)
    for t, r in zip(table, rows):
        assert t["provenance_spec_hash"] == r["provenance"]["spec_hash"]
        assert t["provenance_git_revision"] == r["provenance"]["git_revision"]
        assert t["provenance_engine_version"] == info["engine_version"]
        assert t["seed"] == "7"
        assert json.loads(t["provenance_canonical_spec"]) == json.loads(r["provenance"]["canonical_spec"])
        assert float(t["storage_modulus"]) == r["storage_modulus"]
    exported = json.loads(client.export_results("json", sweep_id=sweep["id"]))
    assert [e["provenance"] for e in exported] == [r["provenance"] for r in rows]


def test_lammps_data_export_names_its_job_spec_and_build(client, sweep):
    r = client.results(sweep_id=sweep["id"])[0]
    st = client.get_state({"job_final": r["job_id"]}, lammps=True)
    p = st["info"]["provenance"]
    assert p["job_id"] == r["job_id"] and p["seed"] == 7
    head = st["lammps_data"].split("\n\n", 1)[0]
    assert f"# shearjam job {r['job_id']}: spec_hash {p['spec_hash']}, engine {p['engine_version']}, " \
           f"git {p['git_revision']}, seed 7" in head
    assert "\n# spec {" in head
