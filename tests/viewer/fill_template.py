#!/usr/bin/python3
"""Fills the viewer template with a scene: fill_template.py TEMPLATE SCENE_JSON OUT_HTML

Does what `fingersynth view` does in C++: replaces the placeholder token (which the template
holds exactly once) with the scene JSON, escaping "</" as "<\\/" (and "<!--" as "\\u003c!--")
so that no text inside the JSON can end or confuse its <script> element.
"""
import json
import sys

TOKEN = "__FINGERSYNTH_SCENE__"


def embed_json(text):
    return text.replace("</", "<\\/").replace("<!--", "\\u003c!--")


def fill(template, scene_text):
    if template.count(TOKEN) != 1:
        raise ValueError(f"the template must contain {TOKEN} exactly once, found {template.count(TOKEN)}")
    return template.replace(TOKEN, embed_json(scene_text))


def main(argv):
    if len(argv) != 4:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    _, template_path, scene_path, out_path = argv
    with open(template_path, encoding="utf-8") as f:
        template = f.read()
    with open(scene_path, encoding="utf-8") as f:
        scene_text = f.read()
    try:
        json.loads(scene_text)
    except ValueError as e:
        print(f"fill_template.py: {scene_path} is not valid JSON: {e}", file=sys.stderr)
        return 1
    try:
        html = fill(template, scene_text)
    except ValueError as e:
        print(f"fill_template.py: {template_path}: {e}", file=sys.stderr)
        return 1
    with open(out_path, "w", encoding="utf-8") as f:
        f.write(html)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
