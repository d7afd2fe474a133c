"""`pvfx-mcp demo`: a whole PromptVFX session through the real MCP tool layer.

A scripted model (pvfx_mcp.demo.scripts + judge) plays the client: it loads
the scene, selects an object per prompt, proposes phases, writes two
hypotheses, looks at the diagnostics and contact sheets, scores them, refines
one, and exports the best of each as MP4. Everything goes through an
in-memory MCP client, so the demo exercises exactly what a real client calls.
"""

from __future__ import annotations

import base64
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from mcp import Client

from pvfx_mcp.demo.judge import judge
from pvfx_mcp.demo.fitting import candidates_from, fitting_prompts
from pvfx_mcp.demo.scripts import DemoPrompt, accel_refinement, demo_prompts
from pvfx_mcp.errors import PvfxError

DEFAULT_ROLES = {"vase": "vase", "vehicle": "bulldozer", "ball": "ball", "keg": "mug", "breather": "plant"}
VIDEO = {"fps": 12, "width": 320, "height": 320}


class ProgressBar:
    """A one-line terminal bar; plain lines when stderr is not a terminal (CI logs)."""

    def __init__(self, total: int, stream=sys.stderr, width: int = 30):
        self.total, self.done, self.stream, self.width = total, 0, stream, width
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.start = time.monotonic()

    def step(self, message: str, n: int = 1) -> None:
        self.done = min(self.total, self.done + n)
        frac = self.done / self.total
        elapsed = time.monotonic() - self.start
        if self.tty:
            bar = "#" * int(frac * self.width) + "-" * (self.width - int(frac * self.width))
            self.stream.write(f"\r[{bar}] {frac:4.0%} {elapsed:5.0f}s  {message[:48]:<48}")
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            self.stream.write(f"[{self.done:>3}/{self.total}] {elapsed:5.0f}s {message}\n")
        self.stream.flush()


@dataclass
class PromptResult:
    key: str
    prompt: str
    object: str
    animation_id: str
    scores: dict[str, int] = field(default_factory=dict)
    critiques: dict[str, str] = field(default_factory=dict)
    best: str = ""
    refinement: str = ""
    sheet: str = ""
    video: str = ""


class DemoFailed(PvfxError):
    pass


def _json(result) -> dict:
    if result.is_error:
        raise DemoFailed(result.content[0].text)
    return json.loads(result.content[0].text)


def _save_image(result, path: Path) -> str:
    for block in result.content:
        if block.type == "image":
            path.write_bytes(base64.b64decode(block.data))
            return str(path)
    raise DemoFailed(f"no image in the result for {path.name}")


TRANSCRIPT: list[str] = []


def _short(text: str, limit: int = 600) -> str:
    return text if len(text) <= limit else text[:limit] + f" ... ({len(text) - limit} more characters)"


async def _call(client: Client, name: str, args: dict):
    """One tool call, recorded for the transcript (arguments, then what the model would read)."""
    result = await client.call_tool(name, args)
    shown = {k: (_short(v, 300) if isinstance(v, str) else v) for k, v in args.items()}
    TRANSCRIPT.append(f"### `{name}`\n\n```json\n{_short(json.dumps(shown, indent=1), 1500)}\n```\n")
    for block in result.content:
        if block.type == "text":
            TRANSCRIPT.append(f"```\n{_short(block.text)}\n```\n")
        elif block.type == "image":
            TRANSCRIPT.append(f"*(image: {block.mime_type}, {len(block.data) * 3 // 4 // 1024} KB)*\n")
    if result.is_error:
        TRANSCRIPT.append("*(tool error)*\n")
    return result


async def play(server, out_dir: Path, scene: str | None, bar: ProgressBar | None = None,
               up: str | None = None) -> list[PromptResult]:
    out_dir.mkdir(parents=True, exist_ok=True)
    TRANSCRIPT.clear()
    results: list[PromptResult] = []
    async with Client(server) as c:
        r = await _call(c, "load_scene", {"path": scene or "tabletop", **({"up": up} if up else {})})
        info = _json(r)
        _save_image(r, out_dir / "scene_overview.jpg")
        scene_id = info["scene_id"]
        labels = info.get("labels") or {}
        bar and bar.step(f"loaded {info['name']} ({info['count']} Gaussians)")
        prompts, how = await _pick_prompts(c, scene_id, labels, out_dir)
        bar and bar.step(f"picked the objects ({how})")
        table = await _support_box(c, scene_id, labels)
        for prompt in prompts:
            results.append(await _one_prompt(c, scene_id, prompt, table, out_dir, bar))
    return results


async def _pick_prompts(c: Client, scene_id: str, labels: dict, out_dir: Path) -> tuple[list[DemoPrompt], str]:
    """Labelled tabletop: the paper's five prompts on the named objects. A user's capture: prompts that fit the
    candidate objects find_objects detects there (see pvfx_mcp.demo.fitting); none: the whole scene."""
    if all(v in labels for v in DEFAULT_ROLES.values()):
        return demo_prompts(DEFAULT_ROLES), "by label"
    r = await _call(c, "find_objects", {"scene_id": scene_id})
    found = _json(r)
    _save_image(r, out_dir / "candidates.jpg")
    layout = _json(await _call(c, "describe_scene", {"scene_id": scene_id, "layout": True})).get("layout")
    prompts = fitting_prompts(candidates_from(found, layout))
    if prompts:
        return prompts, f"{len({p.label for p in prompts})} candidate object(s)"
    return [p for p in demo_prompts({k: "*" for k in DEFAULT_ROLES}) if p.key in ("rainbow", "breathing")], \
        "no candidate object: the whole scene"


async def _support_box(c: Client, scene_id: str, labels: dict) -> dict | None:
    if "table" not in labels:
        return None
    r = await _call(c, "select_gaussians", {"scene_id": scene_id, "label": "table", "preview": False,
                                            "name": "table"})
    return _json(r)


def _selection_args(target: str) -> dict:
    if target == "*":
        return {"all": True}
    if target.startswith("#"):
        return {"candidate": int(target[1:])}
    return {"label": target}


async def _one_prompt(c: Client, scene_id: str, p: DemoPrompt, table: dict | None, out_dir: Path,
                      bar: ProgressBar | None) -> PromptResult:
    def step(msg: str):
        bar and bar.step(f"{p.key}: {msg}")

    r = await _call(c, "select_gaussians", {"scene_id": scene_id, **_selection_args(p.label), "name": p.key,
                                            "preview": False})
    sel = _json(r)
    # Design stage: ask for the instructions and the object's facts, then answer with the plan.
    facts = _json(await _call(c, "propose_phases", {"scene_id": scene_id, "selection_id": sel["selection_id"],
                                                    "description": p.prompt}))["object"]
    constraints = [dict(k) for k in p.constraints]
    for con in constraints:
        if con["kind"] == "stay_within" and table is not None:  # stay on the table top
            con["box"] = [table["bbox_min"], table["bbox_max"]]
    plan = _json(await _call(c, "propose_phases", {
        "scene_id": scene_id, "selection_id": sel["selection_id"], "description": p.prompt, "duration": p.duration,
        "phases": p.phases, "constraints": constraints}))
    anim = plan["animation_id"]
    shown = f"candidate {p.label[1:]}" if p.label.startswith("#") else ("whole scene" if p.label == "*" else p.label)
    res = PromptResult(p.key, p.prompt, shown, anim)
    step("plan stored")
    diagnostics = {}
    for name, code in p.hypotheses.items():
        out = _json(await _call(c, "set_field", {"animation_id": anim, "code": code, "hypothesis": name}))
        diagnostics[name] = await _diagnostics(c, anim, name)
        step(f"hypothesis {name} checked")
    r = await _call(c, "render_snapshots", {"animation_id": anim, "views": p.views, "size": 224,
                                            **({"times": p.times} if p.times else {})})
    res.sheet = _save_image(r, out_dir / f"{p.key}_hypotheses.jpg")
    in_frame = _json(r).get("in_frame") or {}
    step("contact sheet")
    for name in p.hypotheses:
        shown = [v for label, v in in_frame.items() if label.split(" ")[0] == name]
        score, critique = judge(p.key, diagnostics[name], facts, min(shown) if shown else None)
        res.scores[name], res.critiques[name] = score, critique
        ranking = _json(await _call(c, "score", {"animation_id": anim, "hypothesis": name, "score": score,
                                                 "critique": critique}))
    res.best = ranking["best"]
    if p.refine and table is not None:
        ref = _json(await _call(c, "refine", {"animation_id": anim}))
        front = table["bbox_max"][0]
        code = accel_refinement(front, 0.02 * max(facts["extent"]))
        out = _json(await _call(c, "set_field", {"animation_id": anim, "hypothesis": ref["hypothesis"],
                                                 "parent_version": ref["version"], "code": code}))
        score, critique = judge(p.key, await _diagnostics(c, anim, ref["hypothesis"]), facts)
        await _call(c, "score", {"animation_id": anim, "hypothesis": ref["hypothesis"], "score": score,
                                 "critique": critique})
        res.refinement = (f"{ref['hypothesis']} v{ref['version']} -> v{out['version']}: brakes before the table edge "
                          f"(score {res.scores.get(ref['hypothesis'])} -> {score})")
        res.scores[f"{ref['hypothesis']} v{out['version']}"] = score
        r = await _call(c, "render_snapshots", {"animation_id": anim, "hypotheses": [ref["hypothesis"]],
                                                "views": p.views, "size": 224, "times": [0, 1, 2, 3, 4]})
        _save_image(r, out_dir / f"{p.key}_refined.jpg")
        ranking = _json(await _call(c, "describe_animation", {"animation_id": anim}))
        res.best = ranking["best"]
        step("refined")
    job = _json(await _call(c, "export_animation", {"animation_id": anim, "format": "mp4", "view": p.views[0],
                                                    **VIDEO}))
    status = await _wait_job(c, job["job_id"])
    res.video = status["result"]["files"][0]
    step("video exported")
    return res


async def _diagnostics(c: Client, anim: str, hypothesis: str) -> dict:
    """Every number the server has on the current version (what the scripted judge reads)."""
    return _json(await _call(c, "diagnose", {"animation_id": anim, "hypothesis": hypothesis}))["diagnostics"]


async def _wait_job(c: Client, job_id: str, timeout: float = 600.0) -> dict:
    import anyio

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        st = _json(await _call(c, "job_status", {"job_id": job_id}))
        if st["state"] in ("done", "failed", "cancelled"):
            if st["state"] != "done":
                raise DemoFailed(f"export job {job_id} {st['state']}: {st.get('error')}")
            return st
        await anyio.sleep(0.25)
    raise DemoFailed(f"export job {job_id} did not finish in {timeout:.0f} s")


def write_report(results: list[PromptResult], out_dir: Path, scene: str, seconds: float) -> Path:
    lines = ["# pvfx demo report", "", f"Scene: `{scene}`. Played in {seconds:.0f} s through the MCP tools.", "",
             "| prompt | object | scores | best | contact sheet | video |", "| --- | --- | --- | --- | --- | --- |"]
    for r in results:
        scores = ", ".join(f"{k}: {v}" for k, v in r.scores.items())
        lines.append(f"| {r.prompt} | {r.object} | {scores} | {r.best} | {Path(r.sheet).name} | "
                     f"{Path(r.video).relative_to(out_dir) if r.video else ''} |")
    lines += ["", "## Critiques (scripted judge, from the server's diagnostics)", ""]
    for r in results:
        for k, v in r.critiques.items():
            lines.append(f"- **{r.key} {k}**: {v}")
        if r.refinement:
            lines.append(f"- **{r.key} refinement**: {r.refinement}")
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    (out_dir / "transcript.md").write_text("# pvfx demo: every tool call and what the model read\n\n"
                                           + "\n".join(TRANSCRIPT), encoding="utf-8")
    return path
