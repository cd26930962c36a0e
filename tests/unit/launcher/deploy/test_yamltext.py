"""Plain data as YAML text (launcher.deploy.yamltext): exact output, nothing re-typed."""

from __future__ import annotations

import pytest

from launcher.deploy import yamltext


def test_block_mappings_flow_lists_and_quoted_strings() -> None:
    data = {
        "services": {
            "drone-0": {
                "restart": "no",
                "init": True,
                "retries": 3,
                "command": ["swarmd", "--time-scale", "10.0"],
                "depends_on": {"router": {"condition": "service_healthy"}},
                "empty": {},
                "tmpfs": None,
            }
        },
        "list": [{"name": "a", "size": 1.5}, "plain"],
        "no": "a key YAML 1.1 would read as false",
    }
    assert yamltext.dumps(data) == (
        "services:\n"
        "  drone-0:\n"
        '    restart: "no"\n'
        "    init: true\n"
        "    retries: 3\n"
        '    command: ["swarmd", "--time-scale", "10.0"]\n'
        "    depends_on:\n"
        "      router:\n"
        '        condition: "service_healthy"\n'
        "    empty: {}\n"
        "    tmpfs: null\n"
        "list:\n"
        '  - name: "a"\n'
        "    size: 1.5\n"
        '  - "plain"\n'
        '"no": "a key YAML 1.1 would read as false"\n'
    )


def test_strings_with_quotes_and_newlines_are_escaped() -> None:
    assert yamltext.dumps({"k": 'say "hi"\nbye'}) == 'k: "say \\"hi\\"\\nbye"\n'


def test_anything_but_plain_data_is_our_bug() -> None:
    with pytest.raises(TypeError):
        yamltext.dumps({"k": object()})
    with pytest.raises(ValueError):
        yamltext.dumps({"k": float("nan")})
