"""Rule-based splitting of robot instructions into compositional components.

RoboDreamer conditions its video model on an instruction broken into components: per clause, the
action (verb phrase) and each spatial relation (prepositional phrase), e.g.

    "pick up the black bowl next to the ramekin and place it on the plate"
    -> ["pick up the black bowl", "next to the ramekin", "place it", "on the plate"]

The parser is pure Python with small closed word lists: deterministic, offline, no model. Rules:

1. Normalisation. Lowercase; whitespace collapsed; the characters ``.,;:!?"'()[]{}`` are stripped from
   word edges. A ``, ; : . ! ?`` at a word edge is kept as a *break* (a clause-split candidate) only.
   Politeness and request framing are removed: the prefixes of ``POLITE_PREFIXES`` ("please", "could
   you", "i want you to", "go ahead and", "now", ...) at the start of the text or of a clause (after a
   break, "and" or "then"), repeatedly ("could you please"), and the suffixes of ``POLITE_SUFFIXES``
   ("please", "for me", "thank you") before a break, "and", "then", a prepositional phrase or the end.
   So "Can you put the cup for me on the tray, please?" parses as "put the cup on the tray".
2. Clauses. A run of breaks / "and" / "then" ends a clause when the run contains "then" or the next
   word is a verb of ``VERBS`` (and does not open a multi-word preposition, "close to"). Otherwise
   the run's words stay as content, so "pick up the salt and pepper" is one clause.
3. Verb. The first word of a clause is its verb, whatever it is (unknown words are content words),
   unless the clause opens with a prepositional phrase; then it has no verb phrase.
4. Particles. The word right after the verb is a particle of the verb, not a preposition, when the
   pair is in ``PHRASAL_VERBS`` ("turn on the stove" is one component; "put the bowl on the plate"
   is not, because "on" follows the object). A preposition that ends the clause or is immediately
   followed by another preposition has no object (except "from" and "to", rule 5), so it is a particle
   too and stays where it is ("knock coke can over", "pick it up from the table" -> ["pick it up",
   "from the table"]).
5. Phrases. The verb phrase (verb, particle, direct object) runs up to the first preposition; each
   prepositional phrase runs up to the next one. Multi-word prepositions ("next to", "on top of",
   "to the left of", ...) are matched longest first and count as one preposition. "of" never starts
   a phrase: "from bottom shelf of fridge" and "open the top drawer of the cabinet" stay whole.
   "from" and "to" (``COMPOUND_HEADS``) followed by a prepositional phrase form one preposition with it,
   so a source and a destination are one component each: "move the towel from behind the bowl to in
   front of the plate" -> ["move the towel", "from behind the bowl", "to in front of the plate"].

``PARSER_VERSION`` is stored beside parsed components by dataset writers: bump it whenever any output
changes (word lists included).
"""

from __future__ import annotations

PARSER_VERSION = "rules-2"

_BACKENDS = ("rules",)

# Verbs that may start a new clause after "and" / a comma. Words that are mostly nouns in robot
# instructions ("screw", "plug", "hand") are left out so that "the tape and screw" does not split.
VERBS = frozenset(
    """
    align arrange bring carry clean close collect cover drag drop dump empty fetch fill flip fold
    get give go grab grasp hang hold insert knock lay lift load lower move nudge open pick place
    point pour press pull push put raise reach release remove replace return rotate shake shift
    slide spin stack stand store stir sweep swap switch take tilt toggle topple touch transfer
    turn twist uncover unfold unload unstack upend wipe
    """.split()
)

# Single-word prepositions. "of" is deliberately absent: of-phrases stay inside their phrase.
PREPOSITIONS = frozenset(
    """
    above across against along alongside among around at atop behind below beneath beside
    between beyond by down from in inside into near off on onto out outside over through to
    toward towards under underneath up upon with within without
    """.split()
)

# Multi-word prepositions, tried longest first so "to the left of" wins over "to".
_MULTI_WORD = """
    next to | close to | closer to | adjacent to | away from | far from | out of | in between |
    on top of | on the top of | in front of | in back of | in the middle of | in the center of |
    in the centre of | to the left of | to the right of | on the left of | on the right of |
    to the left side of | to the right side of | on the left side of | on the right side of |
    at the top of | at the bottom of | at the edge of
"""
MULTI_WORD_PREPOSITIONS = tuple(
    sorted((tuple(p.split()) for p in _MULTI_WORD.split("|")), key=len, reverse=True)
)

# verb -> particles that directly after it belong to the verb. Only pairs whose particle is also a
# preposition change the output; the others ("slide open") are listed for completeness.
PHRASAL_VERBS = {
    "close": ("up",),
    "flip": ("over", "up"),
    "hold": ("up",),
    "knock": ("down", "over"),
    "lay": ("down",),
    "lift": ("up",),
    "open": ("up",),
    "pick": ("out", "up"),
    "press": ("down", "in"),
    "pull": ("down", "out", "up"),
    "push": ("down", "in", "over"),
    "put": ("away", "back", "down"),
    "set": ("down",),
    "slide": ("open", "closed", "shut"),
    "switch": ("off", "on"),
    "take": ("off", "out"),
    "tip": ("over",),
    "turn": ("off", "on", "over"),
}

# Prepositions that take a prepositional phrase as their object ("from behind the bowl", "to in front of
# the plate", "away from under the table"). Any other preposition right before a preposition is a particle.
COMPOUND_HEADS = frozenset({("from",), ("to",), ("away", "from")})

# Politeness and request framing around an instruction (rule 1), longest first. Prefixes are removed at
# the start of the text and of a clause, repeatedly; suffixes at the end of a clause or before a phrase.
_PREFIXES = """
    please | kindly | now | can you | could you | would you | will you | i want you to | i'd like you to |
    i would like you to | i need you to | go ahead and
"""
_SUFFIXES = "please | for me | thanks | thank you"
POLITE_PREFIXES = tuple(sorted((tuple(p.split()) for p in _PREFIXES.split("|")), key=len, reverse=True))
POLITE_SUFFIXES = tuple(sorted((tuple(p.split()) for p in _SUFFIXES.split("|")), key=len, reverse=True))

_BREAK = ","  # never a word: a lone "," is stripped to nothing by the tokenizer
_SEPARATORS = frozenset((_BREAK, "and", "then"))
_EDGE_PUNCT = ".,;:!?\"'()[]{}"
_BREAK_PUNCT = frozenset(",;:.!?")


def parse_instruction(text: str, *, backend: str = "rules") -> list[str]:
    """Split ``text`` into its components (verb phrases and prepositional phrases, in order).

    ``backend`` is an extension point; only the deterministic ``"rules"`` backend exists.
    Raises ``TypeError`` for non-str ``text`` and ``ValueError`` for text without any word besides politeness.
    """
    if not isinstance(text, str):
        raise TypeError(f"parse_instruction(): 'text' must be a str, got {type(text).__name__}")
    if backend not in _BACKENDS:
        raise ValueError(f"parse_instruction(): unknown backend {backend!r}; available: 'rules'")
    tokens = _tokenize(text)
    if all(t == _BREAK for t in tokens):
        raise ValueError(
            "parse_instruction(): 'text' must be an instruction containing at least one word, "
            f"got {text!r}"
        )
    tokens = _strip_politeness(tokens)
    if all(t in _SEPARATORS for t in tokens):
        raise ValueError(f"parse_instruction(): 'text' holds no instruction besides politeness, got {text!r}")
    return [comp for clause in _split_clauses(tokens) for comp in _parse_clause(clause)]


def _tokenize(text: str) -> list[str]:
    """Lowercased words, with ``_BREAK`` where sentence punctuation touched a word edge."""
    tokens: list[str] = []
    for raw in text.lower().replace("\u2019", "'").split():  # typographic apostrophe: "i\u2019d" -> "i'd"
        word = raw.strip(_EDGE_PUNCT)
        if not word:  # punctuation only, e.g. a detached ","
            if _BREAK_PUNCT.intersection(raw):
                tokens.append(_BREAK)
            continue
        lead, trail = raw[: raw.index(word)], raw[raw.index(word) + len(word) :]
        if _BREAK_PUNCT.intersection(lead):
            tokens.append(_BREAK)
        tokens.append(word)
        if _BREAK_PUNCT.intersection(trail):
            tokens.append(_BREAK)
    return tokens


def _match(words: list[str], i: int, phrases: tuple[tuple[str, ...], ...]) -> int:
    """Length of the first of ``phrases`` that starts at ``words[i]``; 0 when none does."""
    for phrase in phrases:
        if tuple(words[i : i + len(phrase)]) == phrase:
            return len(phrase)
    return 0


def _strip_politeness(tokens: list[str]) -> list[str]:
    """Tokens without polite prefixes at clause starts and polite suffixes at clause ends (rule 1)."""
    kept: list[str] = []
    clause_start = True  # at the start of the text or right after a separator
    stripped_last = False  # whether politeness was removed after the last kept word
    i = 0
    while i < len(tokens):
        n = _match(tokens, i, POLITE_PREFIXES) if clause_start else 0
        if not n:
            n = _match(tokens, i, POLITE_SUFFIXES)
            if n and i + n < len(tokens) and tokens[i + n] not in _SEPARATORS and not _phrase_start(tokens, i + n):
                n = 0  # not at a clause or phrase end: content
        if n:
            stripped_last = True
            i += n
            continue
        kept.append(tokens[i])
        clause_start = tokens[i] in _SEPARATORS
        stripped_last = stripped_last and clause_start
        i += 1
    while stripped_last and kept and kept[-1] in _SEPARATORS:
        kept.pop()  # "pick the cup and please.": no clause is left after the "and"
    return kept


def _split_clauses(tokens: list[str]) -> list[list[str]]:
    """Split at separator runs that introduce a new verb (rule 2); breaks never reach the output."""
    clauses: list[list[str]] = []
    current: list[str] = []
    i = 0
    while i < len(tokens):
        if tokens[i] not in _SEPARATORS:
            current.append(tokens[i])
            i += 1
            continue
        j = i
        while j < len(tokens) and tokens[j] in _SEPARATORS:
            j += 1
        run = tokens[i:j]
        if j < len(tokens) and ("then" in run or _starts_clause(tokens, j)):
            if current:
                clauses.append(current)
            current = []
        else:  # "salt and pepper": the conjunction is content
            current.extend(t for t in run if t != _BREAK)
        i = j
    if current:
        clauses.append(current)
    return clauses


def _starts_clause(words: list[str], i: int) -> bool:
    return words[i] in VERBS and _preposition_length(words, i) <= 1


def _preposition_length(words: list[str], i: int) -> int:
    """Number of words of the preposition starting at ``words[i]``; 0 when there is none."""
    return _match(words, i, MULTI_WORD_PREPOSITIONS) or (1 if words[i] in PREPOSITIONS else 0)


def _phrase_start(words: list[str], i: int) -> int:
    """Length of the preposition at ``i`` if it opens a prepositional phrase, else 0 (rules 4 and 5).

    A compound preposition ("from behind", "to in front of") counts as one."""
    n = _preposition_length(words, i)
    if n == 0 or i + n >= len(words):
        return 0  # not a preposition, or nothing follows: a particle ("knock coke can over")
    if _preposition_length(words, i + n):
        inner = _phrase_start(words, i + n) if tuple(words[i : i + n]) in COMPOUND_HEADS else 0
        return n + inner if inner else 0  # "from behind the bowl"; else a particle ("pick it up from ...")
    return n


def _is_particle(words: list[str]) -> bool:
    """Whether ``words[1]`` is a particle of the verb ``words[0]`` (rule 4)."""
    if len(words) < 2 or words[1] not in PHRASAL_VERBS.get(words[0], ()):
        return False
    return _preposition_length(words, 1) <= 1  # "turn on top of ...": a multi-word preposition wins


def _parse_clause(words: list[str]) -> list[str]:
    """Verb phrase, then one component per prepositional phrase (rules 3-5)."""
    if _phrase_start(words, 0):
        i = 0  # the clause opens with a PP: no verb phrase
    elif _is_particle(words):
        i = 2  # verb + particle ("turn on the stove")
    else:
        i = 1  # verb
    components: list[str] = []
    start = 0
    while i < len(words):
        n = _phrase_start(words, i)
        if n and i > start:
            components.append(" ".join(words[start:i]))
            start = i
        i += n or 1
    components.append(" ".join(words[start:]))
    return components
