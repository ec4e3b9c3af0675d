"""The team remote on a real S3 API (moto's server on 127.0.0.1): push, fresh clone, pull,
`dvc repro` runs nothing; what a teammate sees with wrong credentials or a missing bucket;
and a push cut off by a dead server, which a second `dvc push` completes."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("dvc_s3", reason='needs the s3 extra: "lato2[s3]"')
pytest.importorskip("moto.moto_server.werkzeug_app", reason='needs "moto[server]" (dev extra)')

from tests.e2e_project import dvc, env, make_project, run, tree_bytes  # noqa: E402
from tests.s3server import S3Server  # noqa: E402

pytestmark = pytest.mark.slow

DATA_STAGES = ("ingest", "synth", "sample")
BUCKET = "lato2-team"


@pytest.fixture(scope="module", autouse=True)
def isolated_aws_env() -> Iterator[None]:
    """Credentials come from the DVC config only, never from the machine's AWS setup."""
    with pytest.MonkeyPatch.context() as mp:
        for name in (
            "AWS_PROFILE",
            "AWS_ACCESS_KEY_ID",
            "AWS_SECRET_ACCESS_KEY",
            "AWS_SESSION_TOKEN",
        ):
            mp.delenv(name, raising=False)
        mp.setenv("AWS_CONFIG_FILE", "/nonexistent/aws-config")
        mp.setenv("AWS_SHARED_CREDENTIALS_FILE", "/nonexistent/aws-credentials")
        mp.setenv("AWS_EC2_METADATA_DISABLED", "true")
        yield


@pytest.fixture(scope="module")
def s3() -> Iterator[S3Server]:
    with S3Server() as server:
        server.enable_auth()
        server.client().create_bucket(Bucket=BUCKET)
        try:
            yield server
        finally:
            server.disable_auth()


def _credentials(
    repo: Path, s3: S3Server, remote: str = "shared", secret: str | None = None
) -> None:
    """What each teammate does once: their own keys, in the uncommitted config.local."""
    dvc("remote", "modify", "--local", remote, "access_key_id", s3.key_id, cwd=repo)
    dvc("remote", "modify", "--local", remote, "secret_access_key", secret or s3.secret, cwd=repo)


@pytest.fixture(scope="module")
def project(tmp_path_factory: pytest.TempPathFactory, s3: S3Server) -> Path:
    proj = make_project(tmp_path_factory.mktemp("proj"))
    dvc("repro", *DATA_STAGES, cwd=proj)
    # exactly the README's commands, with the local server as the endpoint
    dvc("remote", "add", "-d", "shared", f"s3://{BUCKET}/lato2", cwd=proj)
    dvc("remote", "modify", "shared", "endpointurl", s3.endpoint, cwd=proj)
    _credentials(proj, s3)
    run(["git", "add", "-A"], proj)
    run(["git", "commit", "-qm", "repro + team remote"], proj)
    return proj


def _cache_objects(repo: Path) -> set[str]:
    """The content-addressed objects (the run cache under runs/ is not pushed by default)."""
    cache = repo / ".dvc" / "cache"
    return {p.relative_to(cache).as_posix() for p in (cache / "files").rglob("*") if p.is_file()}


def _remote_objects(s3: S3Server, prefix: str) -> set[str]:
    return {k[len(prefix) + 1 :] for k in s3.keys(BUCKET) if k.startswith(prefix + "/")}


def _clone(project: Path, dst: Path) -> Path:
    run(["git", "clone", "-q", str(project), str(dst)], dst.parent)
    return dst


def _workspace(repo: Path) -> dict[str, bytes]:
    """Every file a user sees: all but git's and DVC's own state."""
    return {
        k: v
        for k, v in tree_bytes(repo).items()
        if not k.startswith((".git/", ".dvc/tmp/", ".dvc/cache/"))
    }


def _dvc_fails(*args: str, cwd: Path, extra_env: dict[str, str] | None = None) -> str:
    res = subprocess.run(
        [sys.executable, "-m", "dvc", *args],
        cwd=cwd,
        env={**env(), **(extra_env or {})},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode != 0, res.stdout + res.stderr
    return res.stdout + res.stderr


def test_push_clone_pull_is_byte_identical_and_repro_runs_nothing(
    project: Path, s3: S3Server, tmp_path: Path
) -> None:
    dvc("push", cwd=project)
    assert _remote_objects(s3, "lato2") == _cache_objects(project)
    clone = _clone(project, tmp_path / "clone")
    assert {p.name for p in (clone / "build").rglob("*") if p.is_file()} == {".gitignore"}
    _credentials(clone, s3)
    dvc("pull", *DATA_STAGES, cwd=clone)
    assert tree_bytes(clone / "build") == tree_bytes(project / "build")
    assert "up to date" in dvc("status", *DATA_STAGES, cwd=clone)
    out = dvc("repro", *DATA_STAGES, cwd=clone)
    assert "Running stage" not in out, out


def test_pull_with_wrong_credentials_is_a_clear_error_and_changes_nothing(
    project: Path, s3: S3Server, tmp_path: Path
) -> None:
    clone = _clone(project, tmp_path / "clone")
    _credentials(clone, s3, secret="not-the-secret")
    before = _workspace(clone)
    out = _dvc_fails("pull", cwd=clone)
    assert "ERROR" in out and "Traceback" not in out, out
    # "ERROR: failed to connect to s3 (lato2-team/lato2/files/md5) - Forbidden: ... (403) ..."
    assert "failed to connect to s3" in out and "Forbidden" in out, out
    assert _workspace(clone) == before


def test_pull_from_a_missing_bucket_is_a_clear_error_and_changes_nothing(
    project: Path, s3: S3Server, tmp_path: Path
) -> None:
    clone = _clone(project, tmp_path / "clone")
    _credentials(clone, s3)
    dvc("remote", "modify", "--local", "shared", "url", "s3://no-such-bucket/lato2", cwd=clone)
    before = _workspace(clone)
    out = _dvc_fails("pull", cwd=clone)
    assert "ERROR" in out and "Traceback" not in out, out
    # "ERROR: unexpected error - The specified bucket does not exist: ... (NoSuchBucket) ..."
    assert "The specified bucket does not exist" in out, out
    assert _workspace(clone) == before


def test_a_push_cut_off_by_a_dead_server_is_completed_by_a_second_push(
    project: Path, s3: S3Server, tmp_path: Path
) -> None:
    dvc("remote", "add", "--local", "half", f"s3://{BUCKET}/interrupted", cwd=project)
    dvc("remote", "modify", "--local", "half", "endpointurl", s3.endpoint, cwd=project)
    _credentials(project, s3, remote="half")
    want = _cache_objects(project)
    s3.freeze_after_puts(len(want) // 3)
    push = subprocess.Popen(
        [sys.executable, "-m", "dvc", "push", "-r", "half", "-j", "2"],
        cwd=project,
        env={**env(), "AWS_MAX_ATTEMPTS": "1"},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert s3.frozen.wait(timeout=180), "the push never reached the freeze point"
        s3.stop()  # the server dies halfway through the push
        out, _ = push.communicate(timeout=300)
    finally:
        if push.poll() is None:
            push.kill()
        s3.thaw()
        s3.start()  # back on the same port, with what it had stored
    assert push.returncode != 0, out
    half = _remote_objects(s3, "interrupted")
    assert 0 < len(half) < len(want) and half <= want
    out = dvc("push", "-r", "half", cwd=project)
    assert f"{len(want - half)} file" in out, out  # only what was missing
    assert _remote_objects(s3, "interrupted") == want
    clone = _clone(project, tmp_path / "clone")
    _credentials(clone, s3)
    dvc("remote", "modify", "--local", "shared", "url", f"s3://{BUCKET}/interrupted", cwd=clone)
    dvc("pull", *DATA_STAGES, cwd=clone)
    assert tree_bytes(clone / "build") == tree_bytes(project / "build")
