"""Shell completion scripts, read off the argparse parser (commands, options, choices)."""

from __future__ import annotations

import argparse


def _commands(parser: argparse.ArgumentParser) -> dict:
    """command -> (options, {option: choices}, positional choices)."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = {}
    for name, p in sub.choices.items():
        opts, choices, pos = [], {}, []
        for act in p._actions:
            if act.option_strings:
                opts += [o for o in act.option_strings if o.startswith("--")] or act.option_strings
                words = act.choices or getattr(act, "completion_words", None)  # a comma list's words
                if words:
                    for o in act.option_strings:
                        choices[o] = list(words)
            elif act.choices:
                pos += list(act.choices)
        out[name] = (sorted(set(opts)), choices, pos)
    return out


def script(parser: argparse.ArgumentParser, shell: str) -> str:
    """The bash completion function (zsh: the same through bashcompinit)."""
    cmds = _commands(parser)
    lines = ["# hcsynth completion: commands, options and their choices; files otherwise",
             "_hcsynth() {",
             '    local cur prev cmd',
             '    cur="${COMP_WORDS[COMP_CWORD]}"',
             '    prev="${COMP_WORDS[COMP_CWORD-1]}"',
             '    cmd="${COMP_WORDS[1]}"',
             "    if [ \"$COMP_CWORD\" -eq 1 ]; then",
             f'        COMPREPLY=($(compgen -W "{" ".join(sorted(cmds))} --help --version" -- "$cur"))',
             "        return",
             "    fi",
             '    case "$cmd" in']
    for name in sorted(cmds):
        opts, choices, pos = cmds[name]
        lines.append(f"    {name})")
        if choices:
            lines.append('        case "$prev" in')
            for o, ch in sorted(choices.items()):
                lines.append(f'            {o}) COMPREPLY=($(compgen -W "{" ".join(ch)}" -- "$cur")); return ;;')
            lines.append("        esac")
        words = " ".join(opts + pos)
        if pos:  # a choice of words in place of a file
            lines.append(f'        COMPREPLY=($(compgen -W "{words}" -- "$cur"))')
        else:
            lines.append('        if [[ "$cur" == -* ]]; then')
            lines.append(f'            COMPREPLY=($(compgen -W "{words}" -- "$cur"))')
            lines.append("        else")
            lines.append('            COMPREPLY=($(compgen -f -- "$cur"))')
            lines.append("        fi")
        lines.append("        ;;")
    lines += ["    esac", "}", "complete -o filenames -F _hcsynth hcsynth"]
    text = "\n".join(lines) + "\n"
    if shell == "zsh":
        text = "# zsh: the bash completion through bashcompinit\nautoload -U +X bashcompinit && bashcompinit\n" + text
    return text
