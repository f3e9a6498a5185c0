# The participant's page (web/static/*.js, through web/static/i18n.js), in English.
# Every message here has its twin in locales/cs/participant.ftl, with the same
# attributes (web/tests/i18n.test.mjs checks it). Counts use plural selectors.
# Variables shown in “quotes” or as codes are text that is not ours (labels in a
# picture, what the participant typed, codes): the page shows them verbatim.

## Shared words

loading = Loading…
one-moment = One moment…
continue = Continue
confirm = Confirm
saving = Saving…
retry = Try again
notice-ok = OK
contact-label = Questions?
thanks-title = Thank you
ended-title = This participation has ended
ended-thanks = Thank you for taking part.
ended-text = This participation has ended. Thank you.
link-invalid = This study link is no longer valid. Please open the study again from the link you were given.
pilot-banner = Pilot run: this session is kept apart from the data, and the study's statistics and default exports leave it out.

## Said once, above every screen, and while the server cannot be reached

storage-refused = This browser does not let the page keep your answers if the tab is closed or reloaded. Nothing is lost while this tab stays open: please keep it open until the end of the study.
connection-lost = The connection to the study server is lost. Nothing you have done is lost: this page keeps trying and carries on by itself once the server answers. Please keep it open.

## Welcome and consent

closed-title = This study is not open
closed-text = This study is not taking participants at the moment. Thank you for your interest.
consent-agree = I agree to take part
consent-decline = I do not agree
consent-changed = The consent information has changed since you opened this page. Please read it again before you agree.
consent-failed = Your consent could not be saved; please try again.
recorded-heading = What this study records
join-closed = This study is not taking participants at the moment.
join-full = This study has all the participants it needs. Thank you for your interest.
join-already = You have already taken part in this study; it can be taken only once.
join-conflict = You have already begun this study on another device or browser. Please continue there, or enter your resume code below.
join-failed = You could not be signed up. If this keeps happening, please contact the researcher.
join-too-many =
    Many people have joined this study from your network in a short time. Please try again in about { $minutes ->
        [one] one minute
       *[other] { $minutes } minutes
    }.

## Continuing elsewhere with a resume code

resume-elsewhere = Started on another device or browser? Continue with your resume code
resume-code-label = Resume code
resume-placeholder = ABCDE-FGHJK
resume-empty = Please enter the resume code you were shown when you agreed.
resume-not-found = No participation has this resume code. Please check it.
resume-ended = That participation has ended: you have already taken part in this study.
resume-failed = The code could not be checked. If this keeps happening, please contact the researcher.
resume-too-many =
    Too many resume codes were tried from your network. Please try again in about { $minutes ->
        [one] one minute
       *[other] { $minutes } minutes
    }.
resume-code-title = Your resume code
resume-code-text = If you need to continue on another device or browser, open the study link there and enter this code. Please write it down: it is shown only now.
resume-code-here = On this device you do not need it: the study remembers you.

## The withdrawal code: shown with the resume code, and at the foot of every screen

withdrawal-code-title = Your withdrawal code
withdrawal-code-text = This is a different code. With it you can later ask the researcher to delete your data, even after the study has ended. It is also shown at the bottom of every screen of the study.
withdrawal-code-line = Withdrawal code: { $code } — with it you can later ask the researcher to delete your data.

## Declining, and a screen too small

declined-title = Thank you for your time
declined-text = You chose not to take part, and nothing about you was stored. You can close this page.
declined-panel = If you came from Prolific, please return the study there, so that your place goes to someone else.
too-small-title = This study needs a larger screen
too-small-text = Its pictures need a screen of at least { $minWidth } × { $minHeight } pixels, and this one is { $width } × { $height }. Please open the link on a larger device (a computer or a tablet). Nothing was stored.

## About you

register-title = About you
age-label = Your age in years
age-error = Please enter your age in whole years (16 to 120).
gender-legend = Gender
gender-female = Female
gender-male = Male
gender-other = Other
gender-none = Prefer not to say
gender-error = Please choose one (or “{ gender-none }”).
register-failed = Your answers could not be saved. Please check them and try again.
register-conflict = Your answers could not be saved yet: please agree to take part first.

## The parts and their instructions

part-shape = Shape
part-depth = Depth
part-text = Text
loading-instructions = Loading the instructions…
instructions-shape-touch = A small gauge (a disk with a needle) sits on the object's surface. Turn it until the disk lies flat on the surface and the needle sticks straight out of it, like a pin pushed into the surface. Put your finger inside the dashed ring around the gauge and drag; the enlarged gauge in the corner shows the same orientation. Tap { confirm } when it fits.
instructions-shape-keys = A small gauge (a disk with a needle) sits on the object's surface. Turn it until the disk lies flat on the surface and the needle sticks straight out of it, like a pin pushed into the surface. Drag on the gauge with the mouse, or use the arrow keys; the enlarged gauge in the corner shows the same orientation. Press { confirm } (or Enter) when it fits.
instructions-depth-touch = Two labels are placed in or near the object. Decide which of the two is closer to the object's surface: the one whose middle is a shorter distance from the surface, looking straight into the picture, whether it is in front of the surface or behind it. Tap its button.
instructions-depth-keys = Two labels are placed in or near the object. Decide which of the two is closer to the object's surface: the one whose middle is a shorter distance from the surface, looking straight into the picture, whether it is in front of the surface or behind it. Choose its button (or press 1 or 2).
instructions-text-touch = A word is written on the object. Type it and tap { confirm }. If you cannot read it, choose “{ text-unreadable }”.
instructions-text-keys = A word is written on the object. Type it and press { confirm } (or Enter). If you cannot read it, choose “{ text-unreadable }”.
instructions-count =
    { $count ->
        [one] One question.
       *[other] { $count } questions.
    }
instructions-practice =
    First { $practice ->
        [one] one practice question, with its answer
       *[other] { $practice } practice questions, each with its answer
    } shown after it; then { $count ->
        [one] one question.
       *[other] { $count } questions.
    }
begin = Begin
begin-practice = Begin the practice
example-caption-practice = The practice question is about this picture; its answer is shown after it.
example-caption-shape = Example: a gauge set correctly (orange disk, blue needle): the disk lies flat on the surface, the needle points straight out of it.
ball-label = A ball with five gauges set correctly: each disk lies flat on the ball where it sits
ball-caption = On a ball, gauges set correctly: each disk lies flat on the surface where it sits, and looks narrower where the surface turns away.
depth-picture-label = Seen from the side: label { depth-picture-a } just in front of the surface, label { depth-picture-b } far in front of it. { depth-picture-a } is closer to the surface.
depth-picture-caption = Seen from the side: { depth-picture-a } is closer to the surface than { depth-picture-b }. Behind the surface, it is the same.
depth-picture-a = A
depth-picture-b = B
depth-picture-you = you
depth-picture-surface = surface

## A trial

loading-picture = Loading the next picture…
loading-picture-again = Loading the picture again…
picture-preparing = Preparing the picture…
picture-unavailable-retry = This picture cannot be loaded at the moment; trying again…
picture-damaged-retry = The picture was damaged; loading it again…
picture-alt = The picture for this question
practice-tag = Practice · { $part }
practice-not-counted = This one is not counted.
progress-count = { $part } · { $at } of { $total }
progress-label = { $part } progress
small-window-turn-title = Please turn your phone
small-window-larger-title = Please make the window larger
small-window-turn =
    Held { $to ->
        [sideways] sideways
       *[upright] upright
    }, the screen shows the picture large enough. The question waits here, and the time this takes is not counted.
small-window-larger = The picture does not fit this window at the size the study needs. The question waits here, and the time this takes is not counted.
shape-question = Turn the gauge until its disk lies flat on the surface, then confirm.
gauge-label-keys = Gauge: drag it, or turn it with the arrow keys; Enter confirms
gauge-label-touch = Gauge: drag inside its ring to turn it
depth-question = Which label is closer to the object's surface (in front of it or behind it)?
depth-choice =
    “{ $label }” ({ $side ->
        [left] left
       *[right] right
    }) is closer
text-question =
    { $side ->
        [left] The label on the left reads:
        [right] The label on the right reads:
       *[object] The label on the object reads:
    }
text-label = The label reads
text-hint = Type what you read, or choose “{ text-unreadable }”.
text-hint-empty = Please type the label, or choose “{ text-unreadable }”.
text-unreadable = I can't read it
saving-answers = Saving your answers…

## Practice feedback

feedback-title = How you did
feedback-shape =
    { $grade ->
        [good] A good setting.
        [close] Close.
       *[off] Not quite: look again at how the surface turns there.
    } Your gauge is { $off }° away from the surface's true orientation. Under { $good }° is good; under { $close }° is close.
feedback-depth =
    { $correct ->
        [yes] Correct.
       *[no] Not quite.
    } “{ $label }” ({ $side ->
        [left] left
       *[right] right
    }) is the label closer to the surface.
feedback-text =
    { $correct ->
        [yes] Correct.
       *[no] You typed “{ $typed }”.
    } This label reads “{ $text }”.
feedback-text-unreadable = You could not read it. This label reads “{ $text }”.
comparison-label = Your gauge beside the surface's true orientation, { $off }° apart
comparison-yours = Your setting
comparison-truth = The surface
comparison-caption = Green disk, red needle: your setting. Orange disk, blue needle: the surface's true orientation at the gauge, circled in red in the picture.
feedback-next = Next practice question
feedback-last = Start the questions
feedback-counted = The questions that follow are counted, and give no feedback.

## Answers the server refused

refused-title = An answer was not accepted
refused-text = The study server did not accept your answer to a question.
refused-again = That question is asked again now.
refused-button = Answer it again
refused-ended = Your answer could not be stored. Thank you for taking part.

## The end

done-title = Thank you!
done-text = You have finished the study. Your completion code:
copy-code = Copy the code
copied = Copied.
done-redirect = Taking you back to the panel…
done-redirect-now = Continue now

## Problems: a wait that did not end by itself

problem-error-title = Something went wrong on this page
problem-error-text = The page ran into an error, through no fault of yours.
picture-failed-title = This picture could not be loaded
picture-failed-preparing = The picture for the next question did not arrive: the study server took too long to prepare it.
picture-failed-unreachable = The picture for the next question did not arrive: the study server could not be reached.
picture-failed-damaged = The picture for the next question did not arrive: it kept arriving damaged.
picture-failed-unavailable = The picture for the next question did not arrive: the study server could not give it just now.
finish-failed-title = Your answers could not be completed
finish-failed-text = Every answer is stored, but the study could not be closed just now.
language-failed-title = The study could not be loaded
language-failed-text = The page's text did not arrive from the study server.
withdraw-failed-title = Your withdrawal could not be sent
withdraw-failed-text = The study server could not be reached to record your withdrawal. Please try again, or write to the researcher: they can withdraw you by hand.
problem-pending =
    Your answers so far are kept in this tab ({ $pending ->
        [one] one still to be sent
       *[other] { $pending } still to be sent
    }): please keep it open.
problem-nothing-lost = Nothing you have answered is lost.
problem-reference = If it keeps happening, please tell the researcher, quoting this reference: { $reference }

## Withdrawing

withdraw-link = Withdraw from the study
withdraw-title = Withdraw from the study
withdraw-text = You may stop taking part at any time, without giving a reason and without any disadvantage to you.
withdraw-choice = Please choose what happens to the answers you have given so far:
withdraw-keep = Withdraw and keep the answers I gave
withdraw-delete = Withdraw and delete my answers
withdraw-back = Go back to the study
withdrawn-title = You have withdrawn
withdrawn-text = You have withdrawn from the study; nothing more will be recorded.
withdrawn-erased = The answers you gave have been deleted.
withdrawn-kept = The answers you gave are kept for the study.
withdrawn-panel = Please return the study on Prolific (“Return submission”), so that you are not marked as having abandoned it and your place goes to someone else.
withdrawn-code = If you were asked for a code to show that you took part, it is { $code }.

## A label's side, where a picture names no labels

side-left = left
side-right = right
