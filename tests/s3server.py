"""A real S3 API for tests and benches: moto's server, in this process, on 127.0.0.1.

``S3Server`` binds a free port (or a given one, to come back after :meth:`stop`), requires
signed requests from one IAM user with full access (so wrong credentials fail as on AWS), and
can freeze after N object uploads so that a test can stop it in the middle of a ``dvc push``.
Stopping closes the open connections too, as a dead server would. The buckets live in moto's
in-process state, so a server started again on the same port still holds what was uploaded.
"""

from __future__ import annotations

import json
import socket
import threading
import urllib.request
from collections.abc import Callable, Iterable
from typing import Any

import boto3
from moto.moto_server.werkzeug_app import (
    DomainDispatcherApplication,
    MotoRequestHandler,
    create_backend_app,
)
from werkzeug.serving import BaseWSGIServer, make_server

REGION = "us-east-1"
ALLOW_ALL = {
    "Version": "2012-10-17",
    "Statement": [{"Effect": "Allow", "Action": "*", "Resource": "*"}],
}


class _Handler(MotoRequestHandler):
    def setup(self) -> None:
        super().setup()
        self.server.open_connections.add(self.connection)  # type: ignore[attr-defined]

    def finish(self) -> None:
        self.server.open_connections.discard(self.connection)  # type: ignore[attr-defined]
        super().finish()

    def log_request(self, *args: Any, **kwargs: Any) -> None:  # quiet
        pass


class S3Server:
    def __init__(self, port: int = 0) -> None:
        self.port = port
        self._app = DomainDispatcherApplication(create_backend_app)
        self._server: BaseWSGIServer | None = None
        self._thread: threading.Thread | None = None
        self._puts = 0
        self._lock = threading.Lock()
        self._freeze_after: int | None = None
        self.frozen = threading.Event()  # set once uploads are held back
        self._stopped = threading.Event()
        self.key_id = self.secret = ""

    # --------------------------------------------------------------------- lifecycle
    def start(self) -> S3Server:
        self._stopped.clear()
        server = make_server(
            "127.0.0.1", self.port, self._wsgi, threaded=True, request_handler=_Handler
        )
        server.open_connections = set()  # type: ignore[attr-defined]
        self._server, self.port = server, server.server_address[1]
        self._thread = threading.Thread(target=server.serve_forever, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop listening and cut every open connection (requests in flight fail)."""
        self._stopped.set()
        if self._server is None:
            return
        self._server.shutdown()
        for conn in list(self._server.open_connections):  # type: ignore[attr-defined]
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._server.server_close()
        assert self._thread is not None
        self._thread.join()
        self._server = None

    def __enter__(self) -> S3Server:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def endpoint(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    # --------------------------------------------------------------------- accounts and data
    def enable_auth(self) -> tuple[str, str]:
        """Create an IAM user with full access, then require signed requests. Returns its
        (access key id, secret)."""
        iam = self.client("iam", "bootstrap", "bootstrap")
        iam.create_user(UserName="team")
        arn = iam.create_policy(PolicyName="all", PolicyDocument=json.dumps(ALLOW_ALL))["Policy"][
            "Arn"
        ]
        iam.attach_user_policy(UserName="team", PolicyArn=arn)
        key = iam.create_access_key(UserName="team")["AccessKey"]
        self.key_id, self.secret = key["AccessKeyId"], key["SecretAccessKey"]
        self._moto_api("reset-auth", b"0")
        return self.key_id, self.secret

    def disable_auth(self) -> None:
        self._moto_api("reset-auth", b"inf")

    def client(
        self, service: str = "s3", key_id: str | None = None, secret: str | None = None
    ) -> Any:
        return boto3.client(
            service,
            endpoint_url=self.endpoint,
            region_name=REGION,
            aws_access_key_id=key_id or self.key_id or "testing",
            aws_secret_access_key=secret or self.secret or "testing",
        )

    def keys(self, bucket: str) -> list[str]:
        s3, out, token = self.client(), [], None
        while True:
            kw = {"Bucket": bucket, **({"ContinuationToken": token} if token else {})}
            page = s3.list_objects_v2(**kw)
            out += [o["Key"] for o in page.get("Contents", [])]
            if not page.get("IsTruncated"):
                return sorted(out)
            token = page["NextContinuationToken"]

    def _moto_api(self, path: str, body: bytes) -> None:
        req = urllib.request.Request(
            f"{self.endpoint}/moto-api/{path}",
            data=body,
            method="POST",
            headers={"Content-Type": "text/plain"},
        )
        urllib.request.urlopen(req, timeout=10).read()

    # --------------------------------------------------------------------- interruption
    def freeze_after_puts(self, count: int) -> None:
        """After ``count`` object uploads, hold every further request until :meth:`stop`."""
        self._puts, self._freeze_after = 0, count
        self.frozen.clear()

    def _wsgi(self, environ: dict, start_response: Callable) -> Iterable[bytes]:
        if self._freeze_after is not None:
            if self._puts >= self._freeze_after:
                self.frozen.set()
                self._stopped.wait()  # the connection is cut by stop()
                start_response("503 Service Unavailable", [("Content-Length", "0")])
                return [b""]
            if environ["REQUEST_METHOD"] == "PUT" and environ.get("PATH_INFO", "").count("/") >= 2:
                with self._lock:
                    self._puts += 1
        return self._app(environ, start_response)

    def thaw(self) -> None:
        self._freeze_after = None
