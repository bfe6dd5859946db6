#!/usr/bin/env python3
"""A small Python client of the egomap Zenoh map server.

Needs `pip install eclipse-zenoh protobuf`. No generated code and no protoc: the message classes
are built at run time from the schema the server itself serves on `<prefix>/schema` (the encoded
FileDescriptorSet of package egomap.v1), so the client always matches the server's version.

    python3 examples/python_client.py --connect tcp/127.0.0.1:7447 --prefix egomap/robot

It waits for the server, prints its status, asks for the nearest obstacle to a point, sends a
malformed request to show the error reply, and exits 0 when every answer was as expected.
"""

import argparse
import json
import sys
import time

import zenoh
from google.protobuf import descriptor_pb2, descriptor_pool

try:  # protobuf >= 4.21
    from google.protobuf.message_factory import GetMessageClass
except ImportError:  # older protobuf
    from google.protobuf.message_factory import MessageFactory

    _factory = MessageFactory()

    def GetMessageClass(descriptor):  # noqa: N802 (mirrors the protobuf API)
        return _factory.GetPrototype(descriptor)


class Egomap:
    """Typed requests to one robot's server."""

    def __init__(self, session, prefix, timeout):
        self.session = session
        self.prefix = prefix
        self.timeout = timeout
        self.pool = None

    def _get(self, suffix, params="", payload=None):
        selector = f"{self.prefix}/{suffix}" + (f"?{params}" if params else "")
        kwargs = {"timeout": self.timeout}
        if payload is not None:
            kwargs["payload"] = payload
        for reply in self.session.get(selector, **kwargs):
            if reply.ok is not None:
                return True, reply.ok.payload.to_bytes()
            return False, reply.err.payload.to_bytes()
        raise TimeoutError(f"no reply on {selector}")

    def wait_for_server(self, seconds):
        """Retries the schema request until the server's queryables are routed to us."""
        deadline = time.monotonic() + seconds
        while True:
            try:
                ok, data = self._get("schema")
                if ok:
                    self._load_schema(data)
                    return
            except TimeoutError:
                pass
            if time.monotonic() > deadline:
                raise TimeoutError(f"no egomap server on {self.prefix}")
            time.sleep(0.1)

    def _load_schema(self, data):
        fds = descriptor_pb2.FileDescriptorSet.FromString(data)
        self.pool = descriptor_pool.DescriptorPool()
        for file in fds.file:
            self.pool.Add(file)

    def message(self, name):
        """The class of `egomap.v1.<name>`."""
        return GetMessageClass(self.pool.FindMessageTypeByName(f"egomap.v1.{name}"))

    def ask(self, suffix, reply_type, params="", payload=None):
        """Returns the decoded reply, or raises RuntimeError with the server's error message."""
        ok, data = self._get(suffix, params, payload)
        if not ok:
            error = self.message("Error").FromString(data)
            raise RuntimeError(f"server error {error.code}: {error.message}")
        return self.message(reply_type).FromString(data)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", default="tcp/127.0.0.1:7447")
    parser.add_argument("--prefix", default="egomap/robot")
    parser.add_argument("--point", type=float, nargs=3, default=[0.0, 0.0, 0.0])
    parser.add_argument("--timeout", type=float, default=10.0)
    args = parser.parse_args()

    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("peer"))
    config.insert_json5("connect/endpoints", json.dumps([args.connect]))
    config.insert_json5("listen/endpoints", json.dumps([]))
    config.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(config) as session:
        egomap = Egomap(session, args.prefix, args.timeout)
        egomap.wait_for_server(args.timeout)

        status = egomap.ask("status", "Status")
        print(f"status: robot={status.robot} scans_processed={status.scans_processed} "
              f"scan_seq={status.state.scan_seq}")

        x, y, z = args.point
        nearest = egomap.ask("query/nearest", "NearestReply", f"x={x};y={y};z={z}")
        r = nearest.result
        print(f"nearest: found={r.found} distance_m={r.distance_m:.6f} "
              f"point=({r.point.x:.6f},{r.point.y:.6f},{r.point.z:.6f}) "
              f"scan_seq={nearest.state.scan_seq}")

        request = egomap.message("NearestBatchRequest")(points_xyz=[x, y, z, x + 1.0, y, z])
        batch = egomap.ask("query/nearest", "NearestBatchReply", payload=request.SerializeToString())
        print(f"nearest batch: {len(batch.results)} results")

        try:
            egomap.ask("query/nearest", "NearestReply", "x=1;y=oops;z=0")
            print("error: a malformed request was answered", file=sys.stderr)
            return 1
        except RuntimeError as error:
            print(f"bad request rejected: {error}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
