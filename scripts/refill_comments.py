#!/usr/bin/env python3
"""Re-fills `//` comment paragraphs that have a line over the column limit (default 100).

clang-format's own comment reflow breaks only the overflowing line and leaves one-word orphans
("// it."); this refills the whole paragraph instead. A paragraph is a run of `//` lines with the
same indentation and the same text indent; a blank `//` line, a list item ("- ", "1. ") or a change
of indent ends it. Paragraphs whose lines look like code or tables (two spaces inside the text, a
text indent of 3 or more) are left alone and reported, to be wrapped by hand.

  refill_comments.py [--limit 100] [--check] FILE...
"""
import re
import sys

LINE = re.compile(r'^(?P<lead>\s*//+)(?P<gap> *)(?P<text>.*)$')
ITEM = re.compile(r'^(- |\d+\. |\* )')


def parse(line):
    m = LINE.match(line.rstrip('\n'))
    if not m:
        return None
    return m.group('lead'), m.group('gap'), m.group('text')


def refill(words, first_prefix, rest_prefix, limit):
    out, cur = [], first_prefix
    have = False
    for w in words:
        if have and len(cur) + 1 + len(w) > limit:
            out.append(cur)
            cur = rest_prefix + w
        else:
            cur = cur + (' ' if have else '') + w
        have = True
    out.append(cur)
    return out


def process(path, limit, check):
    with open(path, encoding='utf-8') as f:
        lines = f.read().split('\n')
    out, i, changed, manual = [], 0, False, []
    while i < len(lines):
        p = parse(lines[i])
        if p is None or not p[2].strip():
            out.append(lines[i]); i += 1; continue
        lead, gap, text = p
        # The paragraph: this line (maybe a list item) and its continuation lines.
        item = ITEM.match(text)
        cont_gap = gap + (' ' * len(item.group(0)) if item else '')
        j = i + 1
        while j < len(lines):
            q = parse(lines[j])
            if q is None or q[0] != lead or q[1] != cont_gap or not q[2].strip() or ITEM.match(q[2]):
                break
            j += 1
        para = lines[i:j]
        if all(len(l) <= limit for l in para):
            out.extend(para); i = j; continue
        body = [parse(l)[2] for l in para]
        if len(gap) >= 3 or any('  ' in b.strip() for b in body):
            manual.append(i + 1)
            out.extend(para); i = j; continue
        words = ' '.join(b.strip() for b in body).split()
        new = refill(words, lead + gap, lead + cont_gap, limit)
        if new != para:
            changed = True
        out.extend(new)
        i = j
    for n in manual:
        print(f'{path}:{n}: comment over {limit} columns left for a hand wrap', file=sys.stderr)
    if changed and not check:
        with open(path, 'w', encoding='utf-8') as f:
            f.write('\n'.join(out))
    return changed, manual


def main(argv):
    limit, check, files = 100, False, []
    it = iter(argv)
    for a in it:
        if a == '--limit':
            limit = int(next(it))
        elif a == '--check':
            check = True
        else:
            files.append(a)
    bad = False
    for f in files:
        changed, manual = process(f, limit, check)
        if check and (changed or manual):
            print(f'{f}: comments over {limit} columns', file=sys.stderr)
            bad = True
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
