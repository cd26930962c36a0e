# geoswarm: one image for the router, every drone, zombie and GNSS emitter.
#
# Build it with `swarm deploy build` (docs/deploy.md): it makes the build context
# (this file and a wheelhouse, wheels/deps and wheels/app, built on the host) and
# picks BASE: this default where a registry serves it, else a debootstrapped Debian
# bookworm imported as geoswarm-base:bookworm. Nothing below needs the network
# unless BASE lacks iproute2 or iptables (the registry image does; the apt-get
# below adds them there).
ARG BASE=python:3.11-slim-bookworm
FROM ${BASE} AS runtime
# tc (netem) and iptables (the netem fallback) for the link-degradation faults.
RUN if ! command -v tc >/dev/null || ! command -v iptables >/dev/null; then \
        apt-get update \
        && apt-get install -y --no-install-recommends iproute2 iptables \
        && rm -rf /var/lib/apt/lists/*; \
    fi

# The dependencies are installed in a stage of their own, so that the wheels copied
# in stay out of the final image, and its venv is reused until their pins change.
FROM runtime AS deps
RUN python3 -m venv /opt/geoswarm
COPY wheels/deps/ /tmp/wheels/deps/
RUN /opt/geoswarm/bin/pip install --no-index --no-cache-dir --disable-pip-version-check \
        /tmp/wheels/deps/*.whl \
    && /opt/geoswarm/bin/pip uninstall --yes --quiet setuptools

FROM runtime
COPY --from=deps /opt/geoswarm /opt/geoswarm
# A fixed non-root uid: the launcher gives this uid (or the host user's) each
# drone's clue and log file (docs/deploy.md, "Secrets and files").
RUN groupadd --gid 10001 geoswarm \
    && useradd --uid 10001 --gid 10001 --no-create-home --home-dir /nonexistent \
        --shell /usr/sbin/nologin geoswarm
# The project last (with the compiled solver kernels, without its plotting
# dependency): a change to the code rebuilds only this small layer.
COPY wheels/app/ /tmp/wheels/app/
RUN /opt/geoswarm/bin/pip install --no-index --no-deps --no-cache-dir \
        --disable-pip-version-check /tmp/wheels/app/*.whl \
    && rm -rf /tmp/wheels \
    && /opt/geoswarm/bin/python -c \
        "import swarmd.core.search_kernels as k; assert k.COMPILED, 'no compiled kernels'"

ENV PATH=/opt/geoswarm/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    LANG=C.UTF-8
USER 10001:10001
WORKDIR /tmp
CMD ["swarmd", "--help"]
