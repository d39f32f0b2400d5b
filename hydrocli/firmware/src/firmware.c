#include "firmware.h"

#include "device.h"
#include "hal.h"

static device_t dev;

void fw_run(void)
{
    uint8_t buf[256];
    uint32_t t0 = 0, next = 0;
    device_init(&dev);
    for (;;) {
        size_t n;
        while ((n = hal_uart_read(buf, sizeof buf)) > 0)
            device_rx(&dev, buf, n);
        if (hal_link_lost())
            device_link_lost(&dev);
        if (dev.start_pending) {
            dev.start_pending = 0;
            t0 = next = hal_micros();
        }
        uint32_t now = hal_micros();
        if (dev.streaming && (int32_t)(now - next) >= 0) {
            device_tick(&dev, now - t0); /* a late tick runs now; the schedule stays */
            next = t0 + device_tick_time(&dev, dev.k);
        }
        device_drain(&dev);
        if (!dev.streaming || (int32_t)(hal_micros() - next) < 0)
            hal_idle(dev.streaming ? next : now + 20000u, device_tx_pending(&dev));
    }
}
