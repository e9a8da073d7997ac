"""A stand-in gRPC server for the CLI tests: answers GetServerInfo and writes the metadata and
deadline of each call to a file, so a test can check what the CLI sent (e.g. the bearer token).
usage: record_server.py PORT_FILE LOG_FILE [CERT KEY [CLIENT_CA]]
Binds a free loopback port and writes it to PORT_FILE. With CERT and KEY it serves TLS; with
CLIENT_CA too it requires a client certificate signed by that CA (mutual TLS)."""

import json
import sys
import time
from concurrent import futures

import grpc
from shearjam.v1 import shearjam_pb2 as pb
from shearjam.v1 import shearjam_pb2_grpc as pb_grpc

port_file, log_file = sys.argv[1], sys.argv[2]


class Recorder(pb_grpc.ShearJamServicer):
    def GetServerInfo(self, request, context):
        with open(log_file, "a") as f:
            f.write(json.dumps({"metadata": dict(context.invocation_metadata()),
                                "time_remaining": context.time_remaining()}) + "\n")
        return pb.GetServerInfoResponse(version="recorder", engine_version="recorder")


server = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
pb_grpc.add_ShearJamServicer_to_server(Recorder(), server)
if len(sys.argv) >= 5:
    def read(p):
        with open(p, "rb") as f:
            return f.read()
    client_ca = read(sys.argv[5]) if len(sys.argv) >= 6 else None
    creds = grpc.ssl_server_credentials([(read(sys.argv[4]), read(sys.argv[3]))], root_certificates=client_ca,
                                        require_client_auth=client_ca is not None)
    port = server.add_secure_port("127.0.0.1:0", creds)
else:
    port = server.add_insecure_port("127.0.0.1:0")
server.start()
with open(port_file + ".tmp", "w") as f:
    f.write(str(port))
import os  # noqa: E402
os.replace(port_file + ".tmp", port_file)
time.sleep(120)  # the test kills it long before
