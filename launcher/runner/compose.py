"""The compose file of a mission: a router, a container per drone, zombies, emitters,
outsiders.

`ComposePlan.create` decides the layout from a `SwarmSpec` (the same one the local
runner starts processes from, so both fly the same mission) and an optional fault
schedule; `write` puts the file at DIR/deploy/docker-compose.yml and prepares what
it mounts. The per-role settings (healthchecks, stop grace periods, restart
policies, the image's uid) are data, in deploy/compose.json.

- Every drone is its own host: its own container and address on a bridge network of
  the project (internal: no route out), no host networking, the router reached by
  its service name. A schedule with a partition lays the swarm out in sites instead:
  one network and one router per group, the routers joined on a `backbone` network
  (the partition cuts it). This is also how a swarm spreads over hosts.
- Secrets: each drone's clue is a compose secret of its own service alone, from a
  copy in DIR/deploy/secrets (mode 0400, owned by the uid the services run as: the
  host user's, or the image's non-root uid 10001 when the host user is root, who
  may hand files to it). The manifest is mounted read-only.
- Logs: each drone's log file DIR/results/logs/drone-<i>.jsonl is bind-mounted into
  its own container (and no other), so the live view, summary and plot of
  `swarm run` read them as they do for processes.
- TLS (unless the spec has no `tls_dir`: `--no-tls`): every service gets the
  mission CA and its own key and certificate as compose secrets (staged copies,
  mode 0400, under /run/secrets), and runs with `--tls /run/secrets`; the routers also
  get the manifest and the emitters' certificates, for the ACL (docs/security.md).
- Links: the drones dial their router over the spec's transport (tcp/ or udp/,
  launcher.runner.links); a router listens on tcp/ too, for its healthcheck and the
  other sites' routers.
- Outsiders (`--outsiders`): each attacker is a container on the hub's network with
  the manifest (public), under TLS the CA certificate (public), and a folder of their
  own, DIR/results/logs/outsiders, for their stats and a sniffer's records: no clue,
  key, certificate or drone's log.
- NET_ADMIN is added only to the drones a netem fault of the schedule degrades.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from adversary.emitter import emitter_flags, issue_credential
from launcher.deploy import image as images
from launcher.deploy import yamltext
from launcher.runner.faults import Schedule
from launcher.runner.links import endpoint, router_endpoints
from launcher.runner.local import SwarmSpec
from launcher.runner.outsiders import outsider_argv
from swarmd.config import write_bytes_atomic
from swarmd.core.messages import DroneId
from swarmd.mission import Manifest
from swarmd.transport import tls

IN_MANIFEST = "/mission/manifest.json"
IN_ZENOH = "/mission/zenoh.json5"
IN_LOGS = "/logs"
IN_SECRETS = "/run/secrets"
OUTSIDER_LOGS = "outsiders"  # under the run's log folder: what outsiders write
BACKBONE = "backbone"
ROLE_LABEL = "org.geoswarm.role"
DRONE_LABEL = "org.geoswarm.drone"


@dataclass(frozen=True)
class Site:
    """A group of drones behind one router on one network ("" for a one-site swarm)."""

    name: str
    drones: tuple[DroneId, ...]

    @property
    def router(self) -> str:
        return f"router-{self.name}" if self.name else "router"

    @property
    def network(self) -> str:
        return f"site-{self.name}" if self.name else "mission"


@dataclass(frozen=True)
class ComposePlan:
    """Everything the compose file says, decided before anything is written."""

    spec: SwarmSpec
    image: str
    sites: tuple[Site, ...]
    net_admin: frozenset[DroneId]
    user: str  # "uid:gid" every service runs as
    owner: tuple[int, int] | None  # hand staged files to this uid:gid (we are root)
    template: dict[str, Any]
    mission_id: str = ""

    @classmethod
    def create(
        cls, spec: SwarmSpec, manifest: Manifest, schedule: Schedule | None, *, image: str
    ) -> ComposePlan:
        everyone = tuple(DroneId(i) for i in range(manifest.drones))
        groups = schedule.partition if schedule is not None else ()
        sites = tuple(Site(g.name, tuple(DroneId(d) for d in g.drones)) for g in groups)
        template = load_template()
        if os.getuid() == 0:
            user = str(template["image_user"])
            uid, gid = (int(x) for x in user.split(":"))
            owner: tuple[int, int] | None = (uid, gid)
        else:
            user, owner = f"{os.getuid()}:{os.getgid()}", None
        return cls(
            spec=spec,
            image=image,
            sites=sites or (Site("", everyone),),
            net_admin=frozenset(
                DroneId(d) for d in (schedule.netem_drones if schedule is not None else ())
            ),
            user=user,
            owner=owner,
            template=template,
            mission_id=manifest.mission_id,
        )

    @property
    def mission_dir(self) -> Path:
        return self.spec.manifest_path.parent

    @property
    def port(self) -> int:
        return int(self.template["router_port"])

    def site_of(self, drone: DroneId) -> Site:
        return next(s for s in self.sites if drone in s.drones)

    def default_path(self) -> Path:
        return self.mission_dir / "deploy" / "docker-compose.yml"


def load_template() -> dict[str, Any]:
    """deploy/compose.json: the per-role service settings."""
    path = images.deploy_dir() / "compose.json"
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data


def default_image() -> str:
    return images.image_tag()


def write(plan: ComposePlan, out: Path | None = None) -> Path:
    """Write the compose file (default DIR/deploy/docker-compose.yml), the clue copies
    it mounts and fresh, empty log files; returns the file's path."""
    path = (out or plan.default_path()).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    _ensure_certificates(plan)
    _stage_secrets(plan, path.parent / "secrets")
    _fresh_logs(plan)
    write_bytes_atomic(path, yamltext.dumps(document(plan, path.parent)).encode("utf-8"))
    return path


def up_command(path: Path) -> list[str]:
    return ["docker-compose", "-f", str(path), "up"]


def document(plan: ComposePlan, base: Path) -> dict[str, Any]:
    """The compose file's content; paths are relative to `base`, the file's folder."""
    services: dict[str, Any] = {}
    for site in plan.sites:
        services[site.router] = _router(plan, site, base)
    for drone in sorted(d for s in plan.sites for d in s.drones):
        services[f"drone-{int(drone)}"] = _drone(plan, drone, base)
    for emitter in plan.spec.emitters:
        services[f"emitter-{emitter.emitter_id}"] = _emitter(plan, emitter, base)
    for attack in plan.spec.outsiders:
        services[f"outsider-{attack.label}"] = _outsider(plan, attack, base)
    networks = {s.network: dict(plan.template["network"]) for s in plan.sites}
    if len(plan.sites) > 1:
        networks[BACKBONE] = dict(plan.template["network"])
    secrets = {
        _secret(d): {"file": _relative(base / "secrets" / f"drone-{int(d)}.json", base)}
        for s in plan.sites
        for d in s.drones
    }
    for name in _tls_files(plan):
        secrets[name] = {"file": _relative(base / "secrets" / name, base)}
    for emitter in plan.spec.emitters:
        name = _credential(emitter.emitter_id)
        secrets[name] = {"file": _relative(base / "secrets" / f"{name}.json", base)}
    return {"services": services, "networks": networks, "secrets": secrets}


def _role(plan: ComposePlan, role: str, **fill: str) -> dict[str, Any]:
    """The role's settings from the template, with {log} and {port} filled in."""
    settings = json.loads(json.dumps(plan.template["roles"][role]))

    def filled(value: Any) -> Any:
        if isinstance(value, str):
            return value.format(port=plan.port, **fill)
        if isinstance(value, list):
            return [filled(v) for v in value]
        if isinstance(value, dict):
            return {k: filled(v) for k, v in value.items()}
        return value

    service: dict[str, Any] = {"image": plan.image, "user": plan.user}
    service["environment"] = {"HOME": "/tmp", **settings.pop("environment", {})}
    return {**service, **filled(settings)}


def _router(plan: ComposePlan, site: Site, base: Path) -> dict[str, Any]:
    command = ["swarm", "router"]
    for listen in router_endpoints(plan.port, plan.spec.transport, "0.0.0.0"):
        command += ["--listen", listen]
    command += ["--lease", repr(plan.spec.lease_s), "--no-multicast"]
    hub = plan.sites[0]
    if site != hub:  # routers join over tcp/ whatever the drones use: it retransmits
        command += ["--connect", endpoint(plan.port, "tcp", hub.router)]
    service = _role(plan, "router")
    service["command"] = command + _zenoh_flag(plan)
    volumes = _zenoh_volume(plan, base)
    if plan.spec.tls_dir is not None:
        service["command"] += ["--tls", IN_SECRETS, "--manifest", IN_MANIFEST]
        volumes.insert(0, f"{_relative(plan.spec.manifest_path, base)}:{IN_MANIFEST}:ro")
        service["secrets"] = _tls_secrets(plan, tls.ROUTER, everyone=True)
    if volumes:
        service["volumes"] = volumes
    service["networks"] = [site.network] + ([BACKBONE] if len(plan.sites) > 1 else [])
    service["labels"] = {ROLE_LABEL: "router"}
    return service


def _drone(plan: ComposePlan, drone: DroneId, base: Path) -> dict[str, Any]:
    s = plan.spec
    name = f"drone-{int(drone)}"
    strategy = s.zombies.get(drone)
    role = "drone" if strategy is None else "zombie"
    if strategy is None:
        command = ["swarmd"]
    else:
        coalition = ",".join(str(int(z)) for z in sorted(s.zombies))
        command = ["swarm-adversary", "zombie", "--strategy", strategy]
        command += ["--from-step", str(s.from_step), "--coalition", coalition]
        command += ["--seed", str(s.seed)]
    log = f"{IN_LOGS}/{name}.jsonl"
    command += [
        "--manifest", IN_MANIFEST,
        "--clue", f"/run/secrets/{_secret(drone)}",
        "--log", log,
        "--time-scale", repr(s.time_scale),
        "--start-wait", repr(s.start_wait_s),
        "--lease", repr(s.lease_s),
        "--no-multicast",
        *_client_flags(plan, plan.site_of(drone)),
        *_zenoh_flag(plan),
        *_tls_flag(plan),
    ]  # fmt: skip
    service = _role(plan, role, log=log)
    service["command"] = command
    service["volumes"] = [
        f"{_relative(s.manifest_path, base)}:{IN_MANIFEST}:ro",
        f"{_relative(s.log_dir / f'{name}.jsonl', base)}:{log}",
        *_zenoh_volume(plan, base),
    ]
    service["secrets"] = [_secret(drone), *_tls_secrets(plan, tls.drone_name(drone))]
    service["networks"] = [plan.site_of(drone).network]
    service["depends_on"] = {plan.site_of(drone).router: {"condition": "service_healthy"}}
    service["labels"] = {ROLE_LABEL: role, DRONE_LABEL: str(int(drone))}
    if drone in plan.net_admin:
        service["cap_add"] = ["NET_ADMIN"]  # for netem (tc) or its fallback (iptables)
    return service


def _emitter(plan: ComposePlan, emitter: Any, base: Path) -> dict[str, Any]:
    hub = plan.sites[0]
    command = ["swarm-adversary", "emitter", "--manifest", IN_MANIFEST, *emitter_flags(emitter)]
    command += ["--no-multicast", *_client_flags(plan, hub), *_zenoh_flag(plan)]
    # Its authorisation (swarmd.rfauth), issued by the launcher: a secret of its own.
    credential = _credential(emitter.emitter_id)
    command += ["--credential", f"{IN_SECRETS}/{credential}"]
    service = _role(plan, "emitter")
    service["command"] = command + _tls_flag(plan)
    service["secrets"] = [credential]
    if plan.spec.tls_dir is not None:
        service["secrets"] += _tls_secrets(plan, tls.emitter_name(emitter.emitter_id))
    service["volumes"] = [
        f"{_relative(plan.spec.manifest_path, base)}:{IN_MANIFEST}:ro",
        *_zenoh_volume(plan, base),
    ]
    service["networks"] = [hub.network]
    service["depends_on"] = {hub.router: {"condition": "service_healthy"}}
    service["labels"] = {ROLE_LABEL: "emitter"}
    return service


def _outsider(plan: ComposePlan, attack: Any, base: Path) -> dict[str, Any]:
    hub = plan.sites[0]
    tls_ca = None if plan.spec.tls_dir is None else Path(IN_SECRETS) / tls.CA_CERT
    service = _role(plan, "outsider")
    service["command"] = outsider_argv(
        ["swarm-adversary"],
        attack,
        manifest=Path(IN_MANIFEST),
        log_dir=Path(IN_LOGS),
        transport=_client_flags(plan, hub),
        tls_ca=tls_ca,
    )
    service["secrets"] = [] if tls_ca is None else [tls.CA_CERT]
    service["volumes"] = [
        f"{_relative(plan.spec.manifest_path, base)}:{IN_MANIFEST}:ro",
        f"{_relative(outsider_logs(plan.spec.log_dir), base)}:{IN_LOGS}",
    ]
    service["networks"] = [hub.network]
    service["depends_on"] = {hub.router: {"condition": "service_healthy"}}
    service["labels"] = {ROLE_LABEL: "outsider"}
    return service


def outsider_logs(log_dir: Path) -> Path:
    """The folder the outsiders' containers write their stats and records to."""
    return log_dir / OUTSIDER_LOGS


def _client_flags(plan: ComposePlan, site: Site) -> list[str]:
    link = endpoint(plan.port, plan.spec.transport, site.router)
    return ["--mode", "client", "--zenoh-connect", link]


def _zenoh_flag(plan: ComposePlan) -> list[str]:
    return ["--zenoh-config", IN_ZENOH] if plan.spec.zenoh_config is not None else []


def _zenoh_volume(plan: ComposePlan, base: Path) -> list[str]:
    config = plan.spec.zenoh_config
    return [] if config is None else [f"{_relative(config, base)}:{IN_ZENOH}:ro"]


def _tls_flag(plan: ComposePlan) -> list[str]:
    return ["--tls", IN_SECRETS] if plan.spec.tls_dir is not None else []


def _tls_secrets(plan: ComposePlan, name: str, *, everyone: bool = False) -> list[str]:
    """The TLS secrets of identity `name`: the CA, its certificate and key (and for
    a router, `everyone`, the emitters' certificates: its ACL grants their holders)."""
    if plan.spec.tls_dir is None:
        return []
    own = [tls.CA_CERT, f"{name}.pem", f"{name}.key"]
    emitters = [f"{tls.emitter_name(e.emitter_id)}.pem" for e in plan.spec.emitters]
    return own + (emitters if everyone else [])


def _tls_files(plan: ComposePlan) -> list[str]:
    """Every file of the run's identities the services get from tls/ (never the CA key)."""
    if plan.spec.tls_dir is None:
        return []
    names = [tls.ROUTER, *(tls.drone_name(d) for s in plan.sites for d in s.drones)]
    names += [tls.emitter_name(e.emitter_id) for e in plan.spec.emitters]
    return [tls.CA_CERT, *(f"{n}{suffix}" for n in names for suffix in (".pem", ".key"))]


def _ensure_certificates(plan: ComposePlan) -> None:
    """Issue what the run lacks; the router's certificate names every site's router."""
    if plan.spec.tls_dir is None:
        return
    from launcher.deploy import pki  # cryptography: on the host only, never in the image

    pki.ensure(
        plan.mission_dir,
        plan.mission_id,
        plan.spec.drones,
        emitters=[e.emitter_id for e in plan.spec.emitters],
        router_hosts=[s.router for s in plan.sites],
    )


def _secret(drone: DroneId) -> str:
    return f"drone-{int(drone)}-clue"


def _credential(emitter_id: str) -> str:
    return f"emitter-{emitter_id}-credential"


def _relative(path: Path, base: Path) -> str:
    """`path` relative to `base`, always starting with "." (compose v1 reads a bare
    name as a named volume)."""
    text = os.path.relpath(path.resolve(), base.resolve())
    return text if text.startswith(".") else f"./{text}"


def _stage_secrets(plan: ComposePlan, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    folder.chmod(0o700)
    for site in plan.sites:
        for drone in site.drones:
            clue = plan.spec.clue_dir / f"drone-{int(drone)}.json"
            copy = folder / f"drone-{int(drone)}.json"
            write_bytes_atomic(copy, clue.read_bytes(), mode=0o400)
            _hand_over(plan, copy)
    for name in _tls_files(plan):
        assert plan.spec.tls_dir is not None
        copy = folder / name
        write_bytes_atomic(copy, (plan.spec.tls_dir / name).read_bytes(), mode=0o400)
        _hand_over(plan, copy)
    for emitter in plan.spec.emitters:
        issued = issue_credential(plan.spec.manifest_path, emitter)
        copy = folder / f"{_credential(emitter.emitter_id)}.json"
        write_bytes_atomic(copy, issued.read_bytes(), mode=0o400)
        _hand_over(plan, copy)


def _fresh_logs(plan: ComposePlan) -> None:
    """Empty log files, one per drone, owned by the services' uid; a previous run's
    logs and outputs are removed (a log is appended to, and must be this run's)."""
    logs = plan.spec.log_dir
    logs.mkdir(parents=True, exist_ok=True)
    for old in logs.iterdir():
        if old.suffix in (".jsonl", ".out"):
            old.unlink()
    for site in plan.sites:
        for drone in site.drones:
            log = logs / f"drone-{int(drone)}.jsonl"
            log.touch(mode=0o644)
            _hand_over(plan, log)
    if plan.spec.outsiders:  # a previous run's stats must never pass for this one's
        folder = outsider_logs(logs)
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(mode=0o755)
        _hand_over(plan, folder)


def _hand_over(plan: ComposePlan, path: Path) -> None:
    if plan.owner is not None:
        os.chown(path, *plan.owner)
