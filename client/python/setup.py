"""Builds the package with its generated gRPC stubs (shearjam/v1/*_pb2*.py).

The stubs are made at build time from the repository's proto/ by protoc and Debian's
grpc_python_plugin (packages protobuf-compiler, protobuf-compiler-grpc: the same tools CMake uses,
proto/CMakeLists.txt), written into the build folder only. Metadata lives in pyproject.toml.
$SHEARJAM_PROTO_DIR, $PROTOC and $GRPC_PYTHON_PLUGIN override where they are found.
"""

import glob
import os
import shutil
import subprocess

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = os.path.dirname(os.path.abspath(__file__))


def _tool(env: str, name: str) -> str:
    path = os.environ.get(env) or shutil.which(name)
    if not path:
        raise SystemExit(f"shearjam: {name} not found (set ${env}); on Debian: apt-get install "
                         "protobuf-compiler protobuf-compiler-grpc")
    return path


class BuildPyWithStubs(build_py):
    def run(self):
        super().run()
        proto_root = os.environ.get("SHEARJAM_PROTO_DIR") or os.path.join(HERE, "..", "..", "proto")
        protos = sorted(glob.glob(os.path.join(proto_root, "shearjam", "v1", "*.proto")))
        if not protos:
            raise SystemExit(f"shearjam: no shearjam/v1/*.proto under {os.path.abspath(proto_root)}; build from the "
                             "repository's client/python or set $SHEARJAM_PROTO_DIR to its proto/ folder")
        out = os.path.abspath(self.build_lib)
        subprocess.run([_tool("PROTOC", "protoc"), f"--proto_path={proto_root}", f"--python_out={out}",
                        f"--grpc_python_out={out}",
                        f"--plugin=protoc-gen-grpc_python={_tool('GRPC_PYTHON_PLUGIN', 'grpc_python_plugin')}",
                        *protos], check=True)
        # shearjam/__init__.py is ours (copied by build_py); v1 needs its package marker.
        open(os.path.join(out, "shearjam", "v1", "__init__.py"), "a").close()


setup(cmdclass={"build_py": BuildPyWithStubs})
