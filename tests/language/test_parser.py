"""Tests for the rule-based instruction parser (lerobot_robodreamer.language)."""

import pytest

from lerobot_robodreamer.language import PARSER_VERSION, parse_instruction

# (instruction, expected components), grouped by the dataset whose instruction family they come from.
RT1 = [
    ("pick coke can", ["pick coke can"]),
    ("pick coke can from white bowl", ["pick coke can", "from white bowl"]),
    ("move pepsi can near plastic bottle", ["move pepsi can", "near plastic bottle"]),
    ("place water bottle into bottom drawer", ["place water bottle", "into bottom drawer"]),
    ("place water bottle upright", ["place water bottle upright"]),
    ("knock redbull can over", ["knock redbull can over"]),
    ("knock coke can over", ["knock coke can over"]),
    ("open top drawer", ["open top drawer"]),
    ("close middle drawer", ["close middle drawer"]),
    ("pick orange from bottom shelf of fridge", ["pick orange", "from bottom shelf of fridge"]),
    ("pick orange from bottom drawer and place on counter",
     ["pick orange", "from bottom drawer", "place", "on counter"]),
    ("pick rxbar chocolate from middle drawer and place on counter",
     ["pick rxbar chocolate", "from middle drawer", "place", "on counter"]),
    ("pick rxbar chocolate from bottom drawer and place on counter",
     ["pick rxbar chocolate", "from bottom drawer", "place", "on counter"]),
]
LIBERO = [
    ("put the black bowl on the plate", ["put the black bowl", "on the plate"]),
    ("pick up the black bowl", ["pick up the black bowl"]),
    ("pick up the alphabet soup and place it in the basket",
     ["pick up the alphabet soup", "place it", "in the basket"]),
    ("open the top drawer of the cabinet", ["open the top drawer of the cabinet"]),
    ("turn on the stove", ["turn on the stove"]),
    ("put the wine bottle on top of the cabinet", ["put the wine bottle", "on top of the cabinet"]),
    ("pick up the black bowl next to the ramekin and place it on the plate",
     ["pick up the black bowl", "next to the ramekin", "place it", "on the plate"]),
]
CALVIN = [
    ("push the sliding door to the left", ["push the sliding door", "to the left"]),
    ("lift the red block from the table", ["lift the red block", "from the table"]),
    ("place the block in the drawer", ["place the block", "in the drawer"]),
    ("turn on the lightbulb", ["turn on the lightbulb"]),
    ("stack the blocks on top of each other", ["stack the blocks", "on top of each other"]),
    ("rotate the blue block to the right", ["rotate the blue block", "to the right"]),
    ("lift the red block from the slider", ["lift the red block", "from the slider"]),
    ("take the blue block and rotate it to the right", ["take the blue block", "rotate it", "to the right"]),
    ("go towards the red block and push it to the left", ["go", "towards the red block", "push it", "to the left"]),
]
BRIDGE = [
    ("put the spoon in the pot", ["put the spoon", "in the pot"]),
    ("move the pot to the left of the stove", ["move the pot", "to the left of the stove"]),
    ("put corn on the plate", ["put corn", "on the plate"]),
    # No relative-clause rule: "which is" stays with the object, the PP is still separated.
    ("flip pot upright which is in sink", ["flip pot upright which is", "in sink"]),
    ("take the silver pot off the stove", ["take the silver pot", "off the stove"]),
    # A source and a destination are one component each.
    ("put small spoon from basket to tray", ["put small spoon", "from basket", "to tray"]),
    ("take the lid off the pot and put it on the counter", ["take the lid", "off the pot", "put it", "on the counter"]),
]
LANGUAGE_TABLE = [
    ("push the red star to the left of the blue cube", ["push the red star", "to the left of the blue cube"]),
    ("move the green circle next to the yellow heart", ["move the green circle", "next to the yellow heart"]),
    ("slide the blue moon in front of the red pentagon",
     ["slide the blue moon", "in front of the red pentagon"]),
    ("put the yellow heart to the right side of the board",
     ["put the yellow heart", "to the right side of the board"]),
    ("slide the blue cube towards the top left corner", ["slide the blue cube", "towards the top left corner"]),
    ("move the red star closer to the green circle", ["move the red star", "closer to the green circle"]),
    ("nudge the blue moon a bit to the right", ["nudge the blue moon a bit", "to the right"]),
]
# DROID-style free-form speech: politeness and request framing are not components.
DROID = [
    ("could you please put the marker in the cup", ["put the marker", "in the cup"]),
    ("Would you kindly put the lid on the pot?", ["put the lid", "on the pot"]),
    ("I want you to take the towel off the rack", ["take the towel", "off the rack"]),
    ("I'd like you to move the mug next to the laptop.", ["move the mug", "next to the laptop"]),
    ("Go ahead and open the drawer, please.", ["open the drawer"]),
    ("Now pick up the banana and put it in the bowl for me.", ["pick up the banana", "put it", "in the bowl"]),
    ("Please grab the sponge.", ["grab the sponge"]),
    ("Can you place the cup on the tray?", ["place the cup", "on the tray"]),
    ("move the towel from behind the bowl to in front of the plate",
     ["move the towel", "from behind the bowl", "to in front of the plate"]),
]
TABLETOP = [
    ("pick red block", ["pick red block"]),
    ("move red block near blue block", ["move red block", "near blue block"]),
    ("put green block on yellow block", ["put green block", "on yellow block"]),
    ("push blue block to the left of red block", ["push blue block", "to the left of red block"]),
    ("place yellow block into bowl", ["place yellow block", "into bowl"]),
    ("pick green block from bowl", ["pick green block", "from bowl"]),
]
RULES = [
    # "and" between nouns does not split: no verb follows.
    ("pick up the salt and pepper", ["pick up the salt and pepper"]),
    ("put the cup between the plate and the bowl", ["put the cup", "between the plate and the bowl"]),
    # ", then" / "then" / "and then" / a comma before a verb all split clauses.
    ("open the drawer, then put the cup in it", ["open the drawer", "put the cup", "in it"]),
    ("open the drawer then put the cup in it", ["open the drawer", "put the cup", "in it"]),
    ("pick the cup and then zorp it", ["pick the cup", "zorp it"]),
    ("pick the cup, place it on the plate", ["pick the cup", "place it", "on the plate"]),
    # Particles: phrasal verb directly after the verb; object-less preposition anywhere.
    ("knock over the can", ["knock over the can"]),
    ("turn off the light", ["turn off the light"]),
    ("put down the cup on the table", ["put down the cup", "on the table"]),
    ("pick it up from the table", ["pick it up", "from the table"]),
    ("turn the knob on the stove", ["turn the knob", "on the stove"]),
    ("slide open the drawer", ["slide open the drawer"]),
    # Multi-word prepositions that start with a non-preposition or contain one.
    ("put the bowl in between the plates", ["put the bowl", "in between the plates"]),
    ("move the block away from the edge", ["move the block", "away from the edge"]),
    ("take the cup out of the drawer", ["take the cup", "out of the drawer"]),
    # Unknown words are content words; the first word of a clause is the verb whatever it is.
    ("zorp the blicket near the wug", ["zorp the blicket", "near the wug"]),
    # A clause that opens with a preposition has no verb phrase.
    ("next to the bowl", ["next to the bowl"]),
    # "from" / "to" before a prepositional phrase: one compound preposition; other prepositions stay particles.
    ("move the cup from next to the bowl to on top of the box",
     ["move the cup", "from next to the bowl", "to on top of the box"]),
    ("move the block away from under the shelf", ["move the block", "away from under the shelf"]),
    ("take the cat out from under the table", ["take the cat out", "from under the table"]),
    ("move the apple from the left to the right", ["move the apple", "from the left", "to the right"]),
    # Politeness is removed at clause edges and before a phrase, in every clause.
    ("pick the cup and please place it on the plate", ["pick the cup", "place it", "on the plate"]),
    ("will you stack the cups, then put them in the sink please", ["stack the cups", "put them", "in the sink"]),
    ("put the cup for me on the tray", ["put the cup", "on the tray"]),
    ("pick the cup and please.", ["pick the cup"]),
]
ALL_CASES = RT1 + LIBERO + CALVIN + BRIDGE + LANGUAGE_TABLE + DROID + TABLETOP + RULES


@pytest.mark.parametrize(("text", "expected"), ALL_CASES, ids=[text for text, _ in ALL_CASES])
def test_components(text, expected):
    assert parse_instruction(text) == expected


@pytest.mark.parametrize("text", [text for text, _ in ALL_CASES])
def test_components_are_normalised(text):
    components = parse_instruction(text)
    assert components and all(c == " ".join(c.split()) and c == c.lower() and c for c in components)


@pytest.mark.parametrize(
    ("messy", "clean"),
    [
        ("  Move Pepsi Can   near plastic bottle. ", "move pepsi can near plastic bottle"),
        ("PICK UP THE BLACK BOWL!", "pick up the black bowl"),
        ("put the bowl on the plate.\n", "put the bowl on the plate"),
        ('"Pick (up) the cup."', "pick up the cup"),
        ("\tturn on\tthe stove ?", "turn on the stove"),
    ],
)
def test_normalisation(messy, clean):
    assert parse_instruction(messy) == parse_instruction(clean)


@pytest.mark.parametrize(
    "polite",
    [
        "Please put the cup on the tray.",
        "Can you put the cup on the tray?",
        "Could you please put the cup on the tray?",
        "Would you kindly put the cup on the tray?",
        "Will you put the cup on the tray for me?",
        "I want you to put the cup on the tray.",
        "I\u2019d like you to put the cup on the tray.",
        "I would like you to put the cup on the tray, please.",
        "I need you to put the cup on the tray. Thanks!",
        "Go ahead and put the cup on the tray.",
        "Now, put the cup on the tray, thank you.",
        "put the cup on the tray please",
    ],
)
def test_politeness_is_stripped(polite):
    assert parse_instruction(polite) == ["put the cup", "on the tray"]


@pytest.mark.parametrize("text", ["please", "Thank you!", "Can you, please?"])
def test_politeness_alone_raises_value_error(text):
    with pytest.raises(ValueError, match="holds no instruction besides politeness"):
        parse_instruction(text)


def test_sentence_punctuation_splits_clauses():
    expected = ["pick the cup", "place it", "on the plate"]
    assert parse_instruction("Pick the cup. Place it on the plate!") == expected


@pytest.mark.parametrize("text", ["", "   ", "?!", " . , ", "\n\t"])
def test_empty_text_raises_value_error(text):
    with pytest.raises(ValueError, match="'text' must be an instruction containing at least one word"):
        parse_instruction(text)


@pytest.mark.parametrize("bad", [42, None, b"pick cup", ["pick cup"]])
def test_non_str_raises_type_error(bad):
    with pytest.raises(TypeError, match="'text' must be a str"):
        parse_instruction(bad)


def test_unknown_backend_raises():
    assert parse_instruction("pick red block", backend="rules") == ["pick red block"]
    with pytest.raises(ValueError, match="unknown backend 'spacy'"):
        parse_instruction("pick red block", backend="spacy")


def test_deterministic():
    text = "pick up the black bowl next to the ramekin and place it on the plate"
    first = parse_instruction(text)
    assert all(parse_instruction(text) == first for _ in range(5))
    first.append("mutated")  # each call returns a fresh list
    assert parse_instruction(text) != first


def test_parser_version():
    assert isinstance(PARSER_VERSION, str) and PARSER_VERSION
