#!/usr/bin/env python3
"""Checks the relative links of every tracked markdown file.

Every relative link or image target in a *.md file of the repository must
name an existing file or directory, and a #fragment into a markdown file
must name one of its headings (GitHub's heading anchors) or an
<a name/id>. Links inside fenced code blocks and code spans are ignored,
as are URLs with a scheme.

    python3 docs/check_links.py

Exit status 1 and one line per broken link when any is broken.
"""
import os
import re
import subprocess
import sys
import unicodedata

LINK = re.compile(r'!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+"[^"]*")?\s*\)')
REF = re.compile(r'^\s*\[[^\]]+\]:\s*(\S+)', re.M)


def slug(heading):
    h = heading.strip().lower()
    h = re.sub(r'\[([^\]]*)\]\([^)]*\)', r'\1', h)
    h = re.sub(r'[`*~]', '', h)
    out = []
    for ch in h:
        if ch == ' ':
            out.append('-')
        elif ch in '-_' or unicodedata.category(ch)[0] in 'LN' or unicodedata.category(ch) == 'Mn':
            out.append(ch)
    return ''.join(out)


_anchors = {}


def anchors(path):
    if path not in _anchors:
        found, seen, fenced = set(), {}, False
        for line in open(path, encoding='utf-8'):
            if line.startswith('```'):
                fenced = not fenced
                continue
            if fenced:
                continue
            m = re.match(r'^(#{1,6})\s+(.*?)\s*#*\s*$', line)
            if m:
                s = slug(m.group(2))
                n = seen.get(s, 0)
                seen[s] = n + 1
                found.add(s if n == 0 else f'{s}-{n}')
            found.update(re.findall(r'<a\s+(?:name|id)="([^"]+)"', line))
        _anchors[path] = found
    return _anchors[path]


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    root = subprocess.run(['git', 'rev-parse', '--show-toplevel'], capture_output=True,
                          text=True, check=True, cwd=here).stdout.strip()
    os.chdir(root)
    files = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard', '*.md'],
                           capture_output=True, text=True, check=True).stdout.split()
    broken = checked = 0
    for f in filter(os.path.exists, files):
        text = open(f, encoding='utf-8').read()
        text = re.sub(r'^```.*?^```', lambda m: '\n' * m.group(0).count('\n'), text,
                      flags=re.M | re.S)
        text = re.sub(r'`[^`\n]*`', lambda m: ' ' * len(m.group(0)), text)
        targets = [(m.start(), m.group(1)) for m in LINK.finditer(text)]
        targets += [(m.start(), m.group(1)) for m in REF.finditer(text)]
        for pos, t in targets:
            if re.match(r'^[a-z][a-z0-9+.-]*:', t) or t.startswith('//'):
                continue
            checked += 1
            line = text.count('\n', 0, pos) + 1
            path, _, frag = t.partition('#')
            target = os.path.normpath(os.path.join(os.path.dirname(f), path)) if path else f
            if not os.path.exists(target):
                print(f'{f}:{line}: no such file: {t}')
                broken += 1
            elif frag and target.endswith('.md') and frag not in anchors(target):
                print(f'{f}:{line}: no heading #{frag} in {target}')
                broken += 1
    print(f'{checked} relative links in {len(files)} markdown files, {broken} broken')
    return 1 if broken else 0


if __name__ == '__main__':
    sys.exit(main())
