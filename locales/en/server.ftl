# Participant-facing words of the Diaphane server and generator (English).
# Every message here must exist in every other locales/*/server.ftl (a test checks).
# The participant's page has its own catalogue, participant.ftl.

## The page's shell (web/templates/participant.html, message.html)

page-loading = Loading…
page-noscript = This study needs JavaScript. Please enable it, or open the link in another browser.

## Pages shown instead of the study

page-not-found-title = Not found
page-not-found-text = There is nothing at this address.
page-not-allowed-title = Not allowed
page-not-allowed-text = This address does not take that kind of request.
study-not-found-title = Study not found
study-not-found-text = There is no study at this address. Please check the link you were given.
study-not-open-title = This study is not open
study-not-open-text = This study is not taking participants at the moment. If you came from a panel such as Prolific, please return the study there. Thank you for your interest.
study-taken-title = Thank you
study-taken-text = You have already taken part in this study; it can be taken only once.
study-withdrawn-title = You have withdrawn
study-withdrawn-text = You have withdrawn from this study; nothing more is recorded. Thank you for your time.
link-unusable-title = This link cannot be used
link-unusable-text = This link lacks something the study needs. Please open the study again from the place that gave you the link; if it keeps happening, contact the researcher.
in-progress-title = Already in progress
in-progress-text = This study is already open in another tab or browser. Please carry on there, or close it and reload this page.
try-later-title = Please try again in a minute
try-later-text = The study could not be opened just now, through no fault of yours. Please reload this page in a minute; if it keeps happening, contact the researcher.
pilot-finished-title = Pilot run finished
pilot-finished-text = This pilot run is finished. Its answers are kept apart from the data: the study's page in the dashboard lists it as a pilot, and deletes it with one click. Start another pilot from there.

## The consent screen: what the researcher does not write

default-consent = This study is about how people see the shape and depth of semi-transparent objects on a screen. You will set the orientation of small gauges, decide which of two labels is closer to a surface, and retype short words. Taking part is voluntary: you may stop at any time, with the “Withdraw from the study” link on every screen or by closing the page. The data are stored without your name and used for research only.
consent-duration = { $minutes ->
    [one] It takes about { $minutes } minute.
   *[other] It takes about { $minutes } minutes.
}
recorded-answers = Your answer to each question, and how long you took to give it.
recorded-age-gender = Your age and your gender, as you give them.
recorded-ids-prolific = Your Prolific ID and the IDs of this Prolific study and session, which Prolific adds to the link.
recorded-ids-link = The IDs the link you were given carries, if any: a panel ID, and a panel's study and session IDs.
recorded-device = Your device: the size of the screen and of the browser window, the pixel ratio, whether you use a mouse or touch, and the browser's user-agent text (browser, version and operating system); again whenever one of these changes during the study.
recorded-signals = While each picture is shown: how large it was displayed, whether the page was hidden or lost focus, how often and for how long, and whether the window was resized or the server could not be reached.
recorded-signals-fullscreen = While each picture is shown: how large it was displayed, whether the page was hidden or lost focus, how often and for how long, whether the window was resized or the server could not be reached, and how often fullscreen was left.
recorded-times = When you started, when you were last active, and when you finished or withdrew.
recorded-browser = In this browser, until they are stored: your answers, and a random key that keeps a reload from signing you up twice (also stored with your data).
recorded-reports = A short technical report if a picture fails to load or the page hits an error, so that the problem can be fixed.
recorded-address = Your network address is used only in the server's memory, to limit how often requests may come from one network; it is not stored with your data.
rights-withdraw = You may withdraw at any time, without giving a reason, with the “Withdraw from the study” link on every screen, and choose whether the answers you gave so far are kept or deleted. Once you agree you are shown a withdrawal code: with it you can later ask the researcher to delete your data, without telling them anything else.
rights-retention-none = The IDs that could identify you (the panel's IDs and the browser's user-agent text) are kept until the researcher deletes them; your answers are kept for research.
rights-retention-days = { $days ->
    [one] The IDs that could identify you (the panel's IDs and the browser's user-agent text) are deleted { $days } day after the study closes; your answers are kept without them, for research.
   *[other] The IDs that could identify you (the panel's IDs and the browser's user-agent text) are deleted { $days } days after the study closes; your answers are kept without them, for research.
}

## Attention checks, written on their stimuli by the page

attention-shape = For this picture only: set the gauge to point straight at you (a full circle).
attention-depth = For this picture only: choose “{ $word }”.
